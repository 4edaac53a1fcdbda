"""The command line's paper cuts: dvc.yaml's paths as defaults, a model folder, placeholders in --help, dvc
beside the interpreter, a typo'd param key, the baseline decoder's name in show-metrics, and what report --baseline
says of single-seed runs."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from pipeline.config import ConfigError, Params, load_params
from pipeline.config.schema import check_key
from stages.cli import app
from stages.stage_defaults import StageDefaultsError, cmd_options, stage_options, with_stage_defaults

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"

# A pipeline of two foreach stages whose paths are unlike the real dvc.yaml's (a quoted path with a space, a flag
# without a value), so a default that does not come from the stage's cmd shows.
DVC_YAML = """
stages:
  train:
    foreach: [robotcar, nuscenes]
    do:
      cmd: python -m stages train --dataset ${item} --frames in/${item} --pairs 'p q/${item}.parquet' --quiet
        --out m/${item} --checkpoints c/${item} --metrics t/${item}.json
  evaluate:
    foreach: [robotcar]
    do:
      cmd: python -m stages evaluate --dataset ${item} --frames in/${item} --model m/${item}/model.pt
        --test-time-translations tt/${item} --metrics e/${item}.json --report r/${item}.md --qualitative r/q.png
        --bins-csv r/b.csv --per-image r/per_image.csv
"""


@pytest.fixture()
def repo(tmp_path, monkeypatch) -> Path:
    """A working directory holding DVC_YAML, as the repository root would hold dvc.yaml."""
    (tmp_path / "dvc.yaml").write_text(DVC_YAML)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _invoke(args: list[str], **env):
    return CliRunner().invoke(app, args, env=env or None)


# --- dvc.yaml's stage commands as the defaults of train / evaluate / predict ---------------------------------

def test_cmd_options_are_the_option_value_pairs():
    assert cmd_options("python -m stages x --a 1 --flag --b 'two words' --c") == {"--a": "1", "--b": "two words"}


def test_stage_options_substitute_the_item(repo):
    options = stage_options("train", "nuscenes", repo / "dvc.yaml")
    assert options == {"--dataset": "nuscenes", "--frames": "in/nuscenes", "--pairs": "p q/nuscenes.parquet",
                       "--out": "m/nuscenes", "--checkpoints": "c/nuscenes", "--metrics": "t/nuscenes.json"}
    with pytest.raises(StageDefaultsError, match=r"no stage evaluate@nuscenes .*\['robotcar'\]"):
        stage_options("evaluate", "nuscenes", repo / "dvc.yaml")


def test_given_options_win_and_optional_ones_stay_off(repo):
    filled = with_stage_defaults("train", "robotcar", {"--frames": Path("mine"), "--out": None, "--init": None},
                                 required=("--frames", "--out"))
    assert filled == {"--frames": Path("mine"), "--out": Path("m/robotcar"), "--init": None}


@pytest.mark.parametrize("stage, required", [
    ("train", ("--frames", "--pairs", "--out", "--checkpoints")),
    ("evaluate", ("--frames", "--model", "--metrics", "--report", "--qualitative", "--bins-csv")),
])
@pytest.mark.parametrize("dataset", ["robotcar", "nuscenes"])
def test_the_real_dvc_yaml_gives_every_required_option(stage, required, dataset):
    filled = with_stage_defaults(stage, dataset, dict.fromkeys(required), required, REPO / "dvc.yaml")
    assert all(filled[o] is not None and dataset in str(filled[o]) for o in required)


def test_train_takes_the_stage_paths(repo, monkeypatch):
    import pipeline.train.loop
    import pipeline.train.pretrain

    seen = {}
    monkeypatch.setattr(pipeline.train.pretrain, "row_params", lambda p, dataset, init, frames: p)
    monkeypatch.setattr(pipeline.train.loop, "run_training",
                        lambda p, dataset, frames, pairs, out, checkpoints, device, progress: seen.update(
                            frames=frames, pairs=pairs, out=out, checkpoints=checkpoints) or {})
    result = _invoke(["train", "--dataset", "robotcar", "--out", "elsewhere", "--params", str(PARAMS)])
    assert result.exit_code == 0, result.output
    assert seen == {"frames": Path("in/robotcar"), "pairs": Path("p q/robotcar.parquet"), "out": Path("elsewhere"),
                    "checkpoints": Path("c/robotcar")}
    assert not (repo / "t").exists()  # --metrics is written only when given


def test_train_before_extraction_says_so_in_one_line(repo):
    result = _invoke(["train", "--dataset", "robotcar", "--params", str(PARAMS), "--device", "cpu"])
    assert result.exit_code == 1, result.output
    assert result.output.startswith("error: in/robotcar/frames.parquet: no frame manifest"), result.output


def test_evaluate_takes_the_stage_paths(repo, monkeypatch):
    import pipeline.evaluation.evaluate
    from pipeline.data.errors import DataError

    seen = {}

    def stop(model, frames, dataset, cfg, device, progress, log, test_time_dir, translated_dir=None):
        seen.update(model=model, frames=frames, test_time_dir=test_time_dir)
        raise DataError("stopped here")

    monkeypatch.setattr(pipeline.evaluation.evaluate, "run_evaluation", stop)
    result = _invoke(["evaluate", "--dataset", "robotcar", "--params", str(PARAMS)])
    assert result.exit_code == 1 and "stopped here" in result.output
    assert seen == {"model": Path("m/robotcar/model.pt"), "frames": Path("in/robotcar"),
                    "test_time_dir": Path("tt/robotcar")}


def test_outside_the_repository_the_error_names_the_missing_options(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = _invoke(["evaluate", "--dataset", "robotcar", "--frames", "f", "--params", str(PARAMS)])
    assert result.exit_code == 1
    assert "missing option(s) --model, --metrics, --report, --qualitative, --bins-csv (no dvc.yaml" in result.output
    result = _invoke(["train", "--dataset", "robotcar", "--params", str(PARAMS)])
    assert result.exit_code == 1 and "missing option(s) --frames, --pairs, --out, --checkpoints" in result.output
    result = _invoke(["predict", "x.png"])
    assert result.exit_code == 1 and "missing option --checkpoint" in result.output


# --- predict --checkpoint FOLDER holding model.pt -------------------------------------------------------------

@pytest.fixture(scope="module")
def model_folder(tmp_path_factory) -> Path:
    """A folder as `promptmono train` writes it: model.pt of an untrained network (128 x 64)."""
    import torch

    from pipeline.config import LossConfig, ModelConfig, PoseConfig, TrainConfig, to_dict
    from pipeline.models.checkpoint import MODEL_FILE, MODEL_FORMAT
    from pipeline.models.depth_net import DepthNet

    folder = tmp_path_factory.mktemp("model") / "robotcar"
    folder.mkdir()
    cfg = ModelConfig(gcpa=False)
    torch.manual_seed(0)
    torch.save({"format": MODEL_FORMAT, "dataset": "robotcar", "size": [128, 64], "depth": DepthNet(cfg).state_dict(),
                "pose": None, "steps": 0,
                "params": {"model": to_dict(cfg), "pose": to_dict(PoseConfig()), "loss": to_dict(LossConfig()),
                           "train": to_dict(TrainConfig())}}, folder / MODEL_FILE)
    return folder


@pytest.fixture(scope="module")
def image(tmp_path_factory) -> Path:
    import cv2
    import numpy as np

    path = tmp_path_factory.mktemp("images") / "frame.png"
    assert cv2.imwrite(str(path), np.random.default_rng(0).integers(0, 256, (40, 60, 3), dtype=np.uint8))
    return path


def test_predict_reads_the_model_pt_of_a_training_folder(model_folder, image, tmp_path):
    result = _invoke(["predict", str(image), "--checkpoint", str(model_folder), "--out", str(tmp_path / "out"),
                      "--device", "cpu"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output[result.output.rindex("{"):])["depth_maps"] == 1  # after the progress bar
    assert (tmp_path / "out" / "frame_depth.png").is_file()


def test_predict_dataset_takes_the_model_evaluate_scores(model_folder, image, tmp_path, monkeypatch):
    (tmp_path / "dvc.yaml").write_text(DVC_YAML.replace("m/${item}/model.pt", f"{model_folder}/model.pt"))
    monkeypatch.chdir(tmp_path)
    result = _invoke(["predict", str(image), "--dataset", "robotcar", "--out", "out", "--device", "cpu"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "out" / "frame_depth.png").is_file()


# --- <...> placeholders survive the markdown of --help -------------------------------------------------------

PLACEHOLDER = re.compile(r"<[^<>\n]+>")
BOX = re.compile(r"[│╭╮╰╯─]+")


def _commands(command, path=()):
    yield path, command
    for name, sub in (getattr(command, "commands", None) or {}).items():
        yield from _commands(sub, (*path, name))


def _own_texts(command) -> list[str]:
    texts = [command.help or ""] + [p.help for p in command.params if getattr(p, "help", None)
                                     and not getattr(p, "hidden", False)]
    return [t.replace("\\<", "<") for t in texts]  # as written in the source


def _normal(text: str) -> str:
    return " ".join(BOX.sub(" ", text).split())


def test_every_help_keeps_its_placeholders():
    tree = list(_commands(typer.main.get_command(app)))
    checked = []
    for path, command in tree:
        placeholders = {_normal(p) for t in _own_texts(command) for p in PLACEHOLDER.findall(t)}
        if not placeholders:
            continue
        result = _invoke([*path, "--help"], COLUMNS="300", TERMINAL_WIDTH="300")
        assert result.exit_code == 0, result.output
        shown = _normal(result.output)
        lost = sorted(p for p in placeholders if not re.search(r"(?<!\\)" + re.escape(p), shown))  # not as "\<p>"
        assert not lost, f"promptmono {' '.join(path)} --help lost {lost}"
        checked += [(path, p) for p in placeholders]
    # not vacuous: the known placeholders were among those checked
    assert (("train",), "<p>") in checked and (("predict",), "<video stem>") in checked
    assert len(tree) > 20


def test_flags_show_no_value_type_in_help():
    # an on/off flag takes no value: its type column is empty, not "<bool>" (--help, --preview/--no-preview)
    for path in [("synth",), ("train",), ()]:
        result = _invoke([*path, "--help"], COLUMNS="300", TERMINAL_WIDTH="300")
        assert result.exit_code == 0, result.output
        shown = _normal(result.output)
        assert "--help Show this message" in shown
        assert "<bool>" not in shown, f"promptmono {' '.join(path)} --help: {shown}"
    assert "--preview --no-preview Also write" in _normal(_invoke(["synth", "--help"], COLUMNS="300").output)


# --- dvc beside the interpreter -------------------------------------------------------------------------------

def test_dvc_is_found_beside_the_interpreter(tmp_path, monkeypatch):
    from pipeline.evaluation.experiments import dvc_exp_show

    bin_dir, elsewhere = tmp_path / "venv" / "bin", tmp_path / "empty"
    bin_dir.mkdir(parents=True)
    elsewhere.mkdir()
    fake = bin_dir / "dvc"
    fake.write_text('#!/bin/sh\necho \'[{"rev": "workspace", "args": "\'"$*"\'"}]\'\n')
    fake.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(bin_dir / "python"))
    monkeypatch.setenv("PATH", str(elsewhere))
    assert dvc_exp_show(["-A"]) == [{"rev": "workspace", "args": "exp show --json -A"}]
    fake.unlink()
    with pytest.raises(RuntimeError, match="dvc not found beside"):
        dvc_exp_show()


# --- a typo'd key: the override (or the params file) is blamed, with the closest key ---------------------------

def test_a_typo_in_an_override_names_the_closest_key():
    with pytest.raises(ConfigError) as e:
        load_params(PARAMS, ["model.gcpaa=false"])
    assert str(e.value) == "--set model.gcpaa=false: unknown key 'gcpaa' in model; did you mean 'gcpa'?"
    with pytest.raises(ConfigError, match=r"^--set modle\.gcpa=1: unknown key 'modle' in params; did you mean 'model'"):
        load_params(PARAMS, ["modle.gcpa=1"])
    with pytest.raises(ConfigError, match=r"unknown key 'qqqqq' in train; allowed: \["):
        load_params(PARAMS, ["train.qqqqq=1"])


def test_keys_of_mapping_params_are_free():
    for key in ("train.profiles.mine.epochs", "extract.robotcar.test_list.M", "model", "synth.profiles.x"):
        check_key(Params, key)


def test_a_typo_in_the_params_file_names_the_closest_key(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("model:\n  gcpaa: false\n")
    with pytest.raises(ConfigError, match=r"model: unknown key\(s\) 'gcpaa' \(did you mean 'gcpa'\?\); allowed"):
        load_params(path)


# --- show-metrics --depth names the baseline decoder ----------------------------------------------------------

def test_show_metrics_names_the_baseline_decoder(tmp_path):
    doc = {"day": {"60m": {"abs_rel": 0.1}}, "model": {"prompt_module": None, "steps": 3}}
    (tmp_path / "robotcar.json").write_text(json.dumps(doc))
    result = _invoke(["show-metrics", "--depth", "--dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "prompt_module none (baseline decoder)" in result.output and "None" not in result.output


# --- report --baseline: a label of single-seed runs says that training noise is not in its interval ----------

ONE_SEED_LABEL = "one seed: training noise is not in the interval"


def _per_image_of(shift, seed: int):
    """A per-image table of 30 night test images in 6 clusters of 5; seed s moves every configuration alike."""
    import numpy as np
    import pandas as pd

    base = np.linspace(0.2, 0.3, 30) + seed / 100
    return pd.DataFrame({"frame_id": [str(1000 + i) for i in range(30)], "condition": "night", "cap_m": 60.0,
                         "abs_rel": base + shift, "a1": 0.8 - base - shift,
                         "cluster": [f"run/{i // 5}" for i in range(30)]})


def _report_lines(tmp_path, runs: dict, *extra: str) -> list[str]:
    """`promptmono report --exps --baseline base` over ``runs`` (name -> (train.seed, model.gcpa, shift)), the
    per-image tables served in place of each experiment's commit; the lines of the written report."""
    entries = [{"rev": f"rev-{name}", "name": name, "data": {
        "params": {"params.yaml": {"data": {"model": {"gcpa": gcpa}, "train": {"seed": seed}}}},
        "metrics": {"metrics/robotcar.json": {"data": {}}}}} for name, (seed, gcpa, _) in runs.items()]
    show = tmp_path / "show.json"
    show.write_text(json.dumps([{"rev": "main", "name": "main", "data": {}, "experiments": [{"revs": entries}]}]))
    out = tmp_path / "experiments.md"
    result = _invoke(["report", "--exps", "--baseline", "base", "--show-json", str(show), "--out", str(out),
                      "--dataset", "robotcar", "--params", str(PARAMS), *extra])
    assert result.exit_code == 0, result.output
    return out.read_text().splitlines()


def _row(lines: list[str], experiment: str) -> str:
    return next(line for line in lines if line.startswith(f"| {experiment} | night | 60 m | abs_rel |"))


def test_report_baseline_labels_of_single_seeds_say_training_noise_is_not_in_the_interval(tmp_path, monkeypatch):
    import numpy as np

    from pipeline.evaluation import experiments

    wobble = np.repeat(np.random.default_rng(0).normal(0, 0.001, 6), 5)
    flip = np.repeat(np.where(np.arange(6) % 2 == 0, 0.05, -0.05), 5)  # whole clusters gain or lose
    runs = {"base": (0, False, 0.0), "base-s1": (1, False, 0.0),
            "gain": (0, True, -0.02 + wobble),  # seed 0 only: paired with base's seed 0 alone
            "coin": (0, True, flip),
            "both": (0, True, -0.02 + wobble), "both-s1": (1, True, -0.02 - wobble)}
    tables = {f"rev-{name}": _per_image_of(shift, seed) for name, (seed, _, shift) in runs.items()}
    monkeypatch.setattr(experiments, "per_image_table", lambda rev, path: tables.get(rev))
    lines = _report_lines(tmp_path, runs)
    gain, coin, both = _row(lines, "gain"), _row(lines, "coin"), _row(lines, "both")
    assert "| 1 x 6 (30) |" in gain and gain.endswith(f"| **better ({ONE_SEED_LABEL})** |")  # decided
    assert "| 1 x 6 (30) |" in coin and coin.endswith(f"| cannot be decided ({ONE_SEED_LABEL}) |")  # and not
    assert "| 2 x 6 (30) |" in both and "one seed" not in both and "training noise" not in both
    assert any("training noise is not in its interval" in line for line in lines)  # the table's header says why
    lines = _report_lines(tmp_path, runs, "--only", "base", "--only", "base-s1", "--only", "both",
                          "--only", "both-s1")
    assert "| 2 x 6 (30) |" in _row(lines, "both") and not any("training noise" in line for line in lines)
