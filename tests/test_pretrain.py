"""The shared pretrained encoder (stage pretrain): its derived config (Monodepth2 baseline, no L_sd, day images,
4x the budget), the DVC wiring, and a row started from it (the same encoder at step 0, a fresh decoder)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

from pipeline.config import load_params
from pipeline.train.pretrain import (
    ENCODER_FILE,
    KEPT,
    RECORD_FILE,
    REPLACED_TRAIN,
    PretrainError,
    encoder_sections,
    pretrain_params,
    row_params,
)
from tests.conftest import PARAMS, REPO, TINY_TRAIN

#: the tiny profile cut to 1 epoch of 2 steps (a row: 2 steps; its pretraining: 4 x 2 = 8)
MICRO = [*TINY_TRAIN, "--set", "train.profiles.tiny.epochs=1", "--set", "train.profiles.tiny.steps_per_epoch=2"]
PRETRAINED = ["--set", "model.init=pretrained"]


def _overrides(args: list[str]) -> list[str]:
    """The ``key=value`` items of CLI ``--set`` arguments."""
    return [a for a in args if a != "--set"]


def _params(*extra: str):
    return load_params(PARAMS, _overrides(MICRO) + list(extra))


def _pretrain_args(inp: dict, out: Path, ckpt: Path, *extra: str) -> list[str]:
    return ["pretrain", "--dataset", "robotcar", "--frames", str(inp["frames"]), "--out", str(out),
            "--checkpoints", str(ckpt), "--device", "cpu", "--params", str(PARAMS), *MICRO, *extra]


def _state(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# --------------------------------------------------------------------------------------------------
# The derived config and the DVC wiring (pure)
# --------------------------------------------------------------------------------------------------


def test_the_pretraining_run_is_monodepth2_on_day_images_for_4x_the_budget():
    row = _params("model.gcpa=true", "loss.sd_weight=4", "train.data=translated", "train.seed=3")
    run = pretrain_params(row)
    assert run.model.gcpa is False and run.model.prompt_module is None
    assert run.loss.sd_weight == 0.0
    assert run.train.data == "day"
    assert run.train.seed == row.pretrain.seed == 0
    assert run.pose == row.pose and run.model.encoder_layers == row.model.encoder_layers
    row_profile, profile = row.train.selected(), run.train.selected()
    assert row.pretrain.steps_factor == 4
    assert (profile.epochs, profile.final_epochs) == (4 * row_profile.epochs, 4 * row_profile.final_epochs)
    assert profile.steps_per_epoch == row_profile.steps_per_epoch and profile.size == row_profile.size


def test_every_table_row_shares_one_pretraining_run_and_what_it_learns_from_changes_it():
    base = encoder_sections(_params())
    rows = [("model.gcpa=false",), ("model.prompt=pgm_pim",), ("model.cgpb=false",), ("loss.sd_weight=0",),
            ("loss.sd_teacher=ema",), ("train.data=day",), ("train.seed=2",), ("pairs.seed=1",),
            ("model.init=pretrained",), ("train.workers=2",)]
    for row in rows:
        assert encoder_sections(_params(*row)) == base, row
    for changed in (("pose.source=learned",), ("loss.smoothness_weight=0.01",), ("pretrain.seed=1",),
                    ("pretrain.steps_factor=5",), ("model.encoder_layers=50",), ("train.profiles.tiny.lr=0.001",)):
        assert encoder_sections(_params(*changed)) != base, changed


def _stages() -> dict:
    return yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]


def test_the_dvc_stage_lists_exactly_the_params_the_encoder_depends_on_and_feeds_the_rows():
    from dataclasses import fields

    from pipeline.config import TrainConfig
    from pipeline.train.loop import RUN_ONLY_KEYS

    stages = _stages()
    pretrain, train = stages["pretrain"]["do"], stages["train"]["do"]
    train_keys = {f"train.{f.name}" for f in fields(TrainConfig)
                  if f.name not in (*REPLACED_TRAIN, *RUN_ONLY_KEYS)} | {"train.profiles.${train.profile}"}
    expected = ({"model.init", "pose", "pretrain"} | {f"{s}.{n}" for s, names in KEPT.items() for n in names}
                | train_keys)
    assert set(pretrain["params"]) == expected
    assert stages["pretrain"]["foreach"] == stages["train"]["foreach"]
    assert pretrain["outs"] == ["models/pretrained/${item}"]
    assert "models/pretrained/${item}" in train["deps"] and "--init models/pretrained/${item}" in train["cmd"]
    assert not any(d.startswith("data/pairs") or d.startswith("data/translated") for d in pretrain["deps"])


# --------------------------------------------------------------------------------------------------
# The stage and a row started from it
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pretrained(runner, tiny_robotcar, build_shared) -> Path:
    """One tiny pretraining run (out/, ckpt/, metrics.json), shared by the test workers (read-only)."""

    def build(root: Path) -> None:
        from stages.cli import app

        result = runner.invoke(app, _pretrain_args(tiny_robotcar, root / "out", root / "ckpt", *PRETRAINED,
                                                   "--metrics", str(root / "metrics.json")))
        assert result.exit_code == 0, result.output

    return build_shared("pretrain_run", build)


def test_the_pretraining_run_reads_day_images_only(pretrained, tiny_robotcar):
    from pipeline.data.pairs import read_pairs

    record = json.loads((pretrained / "out" / RECORD_FILE).read_text())
    assert record["init"] == "pretrained" and record["run"]["data"] == "day"
    assert record["run"]["views"] == {"identity": 1.0}  # the hard view is always the day image itself
    assert record["run"]["prompt_module"] is None and record["params"]["loss"]["sd_weight"] == 0.0
    day, meta = read_pairs(pretrained / "ckpt" / "day_pairs.parquet")
    rows, _ = read_pairs(tiny_robotcar["pairs"])
    assert meta["conditions"] == [] and meta["hard_views"] == {"identity": 1.0}
    assert day.filter(like="hard_").isna().all().all()
    assert day["target_id"].tolist() == rows["target_id"].tolist()  # the rows' day-clear samples
    by_image = tiny_robotcar["df"].set_index("image")["condition"]
    frames = Path(tiny_robotcar["frames"]).as_posix() + "/"
    used = {p.removeprefix(frames) for col in ("easy_target", "easy_prev", "easy_next") for p in day[col]}
    assert set(by_image.loc[sorted(used)]) == {"day-clear"}


def test_the_encoder_loads_as_model_pretrained_and_a_row_starts_from_it_with_a_fresh_decoder(pretrained,
                                                                                              tiny_robotcar):
    from pipeline.models.encoder import ResnetEncoder
    from pipeline.train.loop import build_nets

    out = pretrained / "out"
    record = json.loads((out / RECORD_FILE).read_text())
    assert record["run"]["steps"] == 4 * 2 and json.loads((pretrained / "metrics.json").read_text())["steps"] == 8
    run_model = _state(pretrained / "ckpt" / "run" / "model.pt")["depth"]
    encoder = ResnetEncoder(18, pretrained=str(out / ENCODER_FILE))  # the layout model.pretrained loads
    trained = {k.removeprefix("encoder."): v for k, v in run_model.items() if k.startswith("encoder.")}
    assert _same(encoder.state_dict(), trained)

    scratch_row = _params()
    row = row_params(_params("model.init=pretrained"), "robotcar", out, tiny_robotcar["frames"])
    assert row.model.pretrained == (out / ENCODER_FILE).as_posix()
    depth, _, _ = build_nets(row, torch.device("cpu"))  # the row at step 0
    fresh, _, _ = build_nets(scratch_row, torch.device("cpu"))
    assert _same(depth.encoder.state_dict(), encoder.state_dict())
    assert not torch.equal(depth.encoder.encoder.conv1.weight, fresh.encoder.encoder.conv1.weight)
    assert _same(depth.decoder.state_dict(), fresh.decoder.state_dict())  # the decoder a scratch row starts with
    assert any(k.startswith("prompt.") for k in depth.decoder.state_dict())  # the row keeps its GCPA
    pretrain_decoder = {k.removeprefix("decoder."): v for k, v in run_model.items() if k.startswith("decoder.")}
    shared = [k for k in pretrain_decoder if k in depth.decoder.state_dict() and "weight" in k]
    assert shared and not any(torch.equal(depth.decoder.state_dict()[k], pretrain_decoder[k]) for k in shared)


def test_a_row_trains_from_the_encoder_through_the_train_stage(runner, pretrained, tiny_robotcar, tmp_path):
    """... and resumes its checkpoint only while the encoder file is the same (a pretraining rerun rewrites it
    in place, same path); a row whose params derive another pretraining run is refused."""
    import shutil

    from stages.cli import app

    init = tmp_path / "init"
    shutil.copytree(pretrained / "out", init)
    args = ["train", "--dataset", "robotcar", "--frames", str(tiny_robotcar["frames"]), "--pairs",
            str(tiny_robotcar["pairs"]), "--init", str(init), "--out", str(tmp_path / "row"),
            "--checkpoints", str(tmp_path / "ckpt"), "--device", "cpu", "--params", str(PARAMS), *MICRO]
    result = runner.invoke(app, [*args, *PRETRAINED])
    assert result.exit_code == 0, result.output
    model = _state(tmp_path / "row" / "model.pt")
    assert model["params"]["model"]["init"] == "pretrained"
    assert model["params"]["model"]["pretrained"] == (init / ENCODER_FILE).as_posix()
    encoder = _state(init / ENCODER_FILE)
    torch.save(encoder | {"conv1.weight": encoder["conv1.weight"] + 0.01}, init / ENCODER_FILE)
    rewritten = runner.invoke(app, [*args, *PRETRAINED])
    assert rewritten.exit_code == 0 and "starting afresh" in rewritten.output, rewritten.output
    stale = runner.invoke(app, [*args, *PRETRAINED, "--set", "loss.smoothness_weight=0.01"])
    assert stale.exit_code == 1 and "pretrained with other params" in stale.output
    assert "loss.smoothness_weight" in stale.output and "promptmono pretrain" in stale.output


def test_a_rerun_resumes_the_finished_run_and_writes_the_same_encoder(runner, pretrained, tiny_robotcar, tmp_path):
    import shutil

    from stages.cli import app

    shutil.copytree(pretrained / "ckpt", tmp_path / "ckpt")
    result = runner.invoke(app, _pretrain_args(tiny_robotcar, tmp_path / "out", tmp_path / "ckpt", *PRETRAINED))
    assert result.exit_code == 0, result.output
    assert "resuming from" in result.output and "at step 8/8" in result.output
    assert (tmp_path / "out" / ENCODER_FILE).read_bytes() == (pretrained / "out" / ENCODER_FILE).read_bytes()
    assert (tmp_path / "out" / RECORD_FILE).read_text() == (pretrained / "out" / RECORD_FILE).read_text()


def test_scratch_writes_only_a_record_that_a_pretrained_row_refuses(runner, tiny_robotcar, tmp_path):
    from stages.cli import app

    result = runner.invoke(app, _pretrain_args(tiny_robotcar, tmp_path / "out", tmp_path / "ckpt"))
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [RECORD_FILE]
    assert json.loads((tmp_path / "out" / RECORD_FILE).read_text()) == {"init": "scratch", "dataset": "robotcar"}
    assert not (tmp_path / "ckpt").exists()
    assert row_params(_params(), "robotcar", tmp_path / "out") == _params()  # scratch rows ignore it
    with pytest.raises(PretrainError, match="holds no encoder"):
        row_params(_params("model.init=pretrained"), "robotcar", tmp_path / "out")
    with pytest.raises(PretrainError, match="--init"):
        row_params(_params("model.init=pretrained"), "robotcar", None)
