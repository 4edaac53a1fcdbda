"""The transfer gap: day test frames translated by the GAN (G_A), scored against their own day GT beside the
rendered night frames (stage gan_translate_day_test, pipeline/evaluation/translated.py, the claims on them)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from typer.testing import CliRunner

from pipeline.config.evaluation import EvalConfig
from pipeline.data.errors import DataError
from pipeline.data.images import read_rgb
from pipeline.data.manifest import read_frames
from pipeline.evaluation.claims import HOLDS, UNDECIDED, evaluate_claims, paper_claims
from pipeline.evaluation.evaluate import run_evaluation
from pipeline.evaluation.tables import depth_table
from pipeline.evaluation.testset import read_test_set
from pipeline.evaluation.translated import add_translated_conditions
from tests.conftest import PARAMS, write_untrained_model

SIZE = (128, 64)  # network input [W, H] of the test model


@pytest.fixture(scope="module")
def frames(tiny_robotcar) -> Path:
    """The session's tiny RobotCar extraction (read-only)."""
    return tiny_robotcar["frames"]


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    return write_untrained_model(tmp_path_factory.mktemp("model") / "model.pt", SIZE)


def _day_targets(frames: Path) -> pd.DataFrame:
    df, _ = read_frames(frames / "frames.parquet")
    return df[(df["split"] == "test") & (df["role"] == "target") & (df["condition"] == "day-clear")]


def _write_translations(frames: Path, root: Path, image_of, source: str = "day-test") -> Path:
    """``root/night/<image>`` = ``image_of(rel)`` for every day test target, and its record, as the stage writes."""
    import cv2

    day = _day_targets(frames)
    for rel in day["image"]:
        (root / "night" / rel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / "night" / rel), cv2.cvtColor(image_of(rel), cv2.COLOR_RGB2BGR))
    record = {"dataset": "robotcar", "target": "night", "condition": "night", "source": source,
              "checkpoint_sha256": "x", "images": len(day), "frame_ids": list(day["frame_id"])}
    (root / "night" / "translated.json").write_text(json.dumps(record))
    return root


def _bright(frames: Path):
    return lambda rel: np.clip(read_rgb(frames / rel).astype(int) * 3, 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------------
# The stage
# --------------------------------------------------------------------------------------------------


def test_the_stage_translates_every_day_test_frame_with_g_a_at_its_own_path(runner, frames, tmp_path):
    from pipeline.models.cyclegan import ResnetGenerator
    from stages.cli import app

    torch.manual_seed(0)
    ckpt = tmp_path / "latest_net_G_A.pth"
    torch.save(ResnetGenerator(8, 2).state_dict(), ckpt)
    out = tmp_path / "day-test" / "robotcar" / "night"
    args = ["gan", "translate-day-test", "--dataset", "robotcar", "--target", "night", "--checkpoint", str(ckpt),
            "--frames", str(frames), "--out", str(out), "--metrics", str(tmp_path / "m.json"), "--params",
            str(PARAMS)]
    on = runner.invoke(app, [*args, "--set", "eval.translated_day_test=true"])
    assert on.exit_code == 0, on.output
    day = _day_targets(frames).sort_values("image")
    written = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.suffix != ".json")
    assert written == list(day["image"]) and len(written) > 0  # one per day test frame, at the day frame's path
    record = json.loads((out / "translated.json").read_text())
    assert record["frame_ids"] == list(day["frame_id"]) and record["images"] == len(day)
    assert (record["source"], record["direction"], record["condition"]) == ("day-test", "to-target", "night")
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["images"] == len(day) and metrics["seconds"] >= 0 and "frame_ids" not in metrics
    for rel in day["image"]:
        original, translated = read_rgb(frames / rel), read_rgb(out / rel)
        assert translated.shape == original.shape and not np.array_equal(translated, original)
    # each translation maps to its day frame, and so to the day frame's GT
    test_set, _ = add_translated_conditions(read_test_set(frames, "robotcar"), frames, out.parent)
    day_frames = {f.frame_id: f for f in test_set.of("day")}
    translated = test_set.of("night_translated")
    assert [f.frame_id for f in translated] == list(day_frames) and translated
    for f in translated:
        assert f.gt == day_frames[f.frame_id].gt
        assert f.image == out / day_frames[f.frame_id].image.relative_to(frames)

    off = runner.invoke(app, [*args, "--set", "eval.translated_day_test=false"])  # the switch off: only the record
    assert off.exit_code == 0, off.output
    assert json.loads((out / "translated.json").read_text())["source"] == "unavailable"
    assert not [p for p in out.rglob("*") if p.suffix != ".json"]
    with pytest.raises(DataError, match="translated nothing"):
        add_translated_conditions(read_test_set(frames, "robotcar"), frames, out.parent)
    bad = runner.invoke(app, [a if a != str(ckpt) else str(tmp_path / "nope.pth") for a in args]
                        + ["--set", "eval.translated_day_test=true"])
    assert bad.exit_code != 0 and "Traceback" not in bad.output


# --------------------------------------------------------------------------------------------------
# evaluate
# --------------------------------------------------------------------------------------------------


def test_the_translated_condition_is_the_day_frames_with_the_day_gt_and_clusters(frames, model_file, tmp_path):
    """Translations that are copies of the day images must score exactly as the day frames (same GT, clusters,
    baselines); brighter ones change the translated scores only."""
    on = EvalConfig(bootstrap_resamples=10, translated_day_test=True)
    plain = run_evaluation(model_file, frames, "robotcar", EvalConfig(bootstrap_resamples=10), progress=False)
    copies = _write_translations(frames, tmp_path / "copies", lambda rel: read_rgb(frames / rel))
    same = run_evaluation(model_file, frames, "robotcar", on, progress=False, translated_dir=copies)
    assert same.conditions == ("day", "night", "night_translated")
    rows = {c: [r for r in same.per_image if r["condition"] == c] for c in same.conditions}
    own = [r for r in same.per_image if r["condition"] != "night_translated"]
    _assert_rows_match(own, plain.per_image)  # the test set's own frames: unchanged
    assert len(rows["night_translated"]) == len(rows["day"]) > 0
    _assert_rows_match([{**r, "condition": "day"} for r in rows["night_translated"]], rows["day"])  # ids, GT, clusters
    for block in (same.metrics, *same.baselines.values()):
        day, translated = block["day"], block["night_translated"]
        for part in ("40m", "60m", *(("counts", k) for k in day["counts"])):
            assert _part(translated, part) == pytest.approx(_part(day, part), rel=1e-5)
    days = len(read_test_set(frames, "robotcar").of("day"))
    assert same.translated_day_test == {"night_translated": {"rendered": "night", "target": "night", "images": days,
                                                             "checkpoint_sha256": "x"}}
    assert any("night_translated" in n and "day GT" in n for n in same.notes)

    bright = run_evaluation(model_file, frames, "robotcar", on, progress=False,
                            translated_dir=_write_translations(frames, tmp_path / "bright", _bright(frames)))
    changed = [r for r in bright.per_image if r["condition"] == "night_translated"]
    assert [r["abs_rel"] for r in changed] != [r["abs_rel"] for r in rows["day"]]  # other images
    # scored on the day GT's pixels, whatever the image
    assert [(r["frame_id"], r["valid_pixels"]) for r in changed] == [(r["frame_id"], r["valid_pixels"])
                                                                    for r in rows["day"]]
    _assert_rows_match([r for r in bright.per_image if r["condition"] != "night_translated"], plain.per_image)


def _part(block: dict, part):
    """``block[part]`` or, for a tuple, ``block[a][b]``: one flat level of a condition's metrics block."""
    return block[part] if isinstance(part, str) else block[part[0]][part[1]]


def _assert_rows_match(rows: list[dict], expected: list[dict]) -> None:
    """Per-image rows equal, their floats to float32 rounding (batches of other sizes may sum in another order)."""
    assert len(rows) == len(expected)
    for row, want in zip(rows, expected):
        assert row.keys() == want.keys()
        assert {k: v for k, v in row.items() if isinstance(v, str)} == {k: v for k, v in want.items()
                                                                         if isinstance(v, str)}
        assert {k: v for k, v in row.items() if not isinstance(v, str)} == pytest.approx(
            {k: v for k, v in want.items() if not isinstance(v, str)}, rel=1e-5, abs=1e-9)


def test_the_cli_writes_the_translated_condition_to_metrics_csv_report_and_table(frames, model_file, tmp_path):
    from stages.cli import app

    root = _write_translations(frames, tmp_path / "day-test", _bright(frames))
    out = {k: tmp_path / k for k in ("m.json", "r.md", "q.png", "b.csv", "p.csv")}
    args = ["evaluate", "--dataset", "robotcar", "--frames", str(frames), "--model", str(model_file),
            "--translated-day-test", str(root), "--metrics", str(out["m.json"]), "--report", str(out["r.md"]),
            "--qualitative", str(out["q.png"]), "--bins-csv", str(out["b.csv"]), "--per-image", str(out["p.csv"]),
            "--device", "cpu", "--params", str(PARAMS), "--set", "eval.bootstrap_resamples=20",
            "--set", "eval.translated_day_test=true"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    doc = json.loads(out["m.json"].read_text())
    assert doc["night_translated"]["60m"]["abs_rel"] > 0
    assert doc["translated_day_test"]["night_translated"]["images"] == doc["day"]["counts"]["frames"]
    per_image = pd.read_csv(out["p.csv"], dtype={"frame_id": str, "cluster": str})
    translated, day = (per_image[per_image["condition"] == c] for c in ("night_translated", "day"))
    assert list(translated["frame_id"]) == list(day["frame_id"]) and list(translated["cluster"]) == list(day["cluster"])
    report = out["r.md"].read_text()
    assert "### Night (day test frames translated by the GAN, day GT): " in report
    table = depth_table("robotcar", doc)
    assert any(line.startswith("night_translated") for line in table.splitlines())
    assert "*_translated: the day test frames translated" in table

    missing = CliRunner().invoke(app, [a if a != str(root) else str(tmp_path / "none") for a in args])
    assert missing.exit_code == 1 and "run the gan_translate_day_test stage" in missing.output


def test_missing_stale_or_wrong_translations_are_refused_naming_the_file(frames, model_file, tmp_path):
    on = EvalConfig(bootstrap_resamples=10, translated_day_test=True)
    test_set = read_test_set(frames, "robotcar")
    with pytest.raises(DataError, match="no folder of translated day test frames"):
        run_evaluation(model_file, frames, "robotcar", on, progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match=r"no translated day test frames for the test condition\(s\) \['night'\]"):
        add_translated_conditions(test_set, frames, tmp_path / "empty")
    root = _write_translations(frames, tmp_path / "stale", lambda rel: read_rgb(frames / rel))
    gone = root / "night" / _day_targets(frames)["image"].iloc[-1]
    gone.unlink()
    with pytest.raises(DataError, match="re-run gan_translate_day_test") as e:
        add_translated_conditions(test_set, frames, root)
    assert str(gone) in str(e.value)
    test_time = _write_translations(frames, tmp_path / "test-time", lambda rel: read_rgb(frames / rel), "test")
    with pytest.raises(DataError, match="expected the translated day test frames"):
        add_translated_conditions(test_set, frames, test_time)  # gan_translate_test's folder passed by mistake
    (root / "night" / "translated.json").write_text(json.dumps({"source": "unavailable", "reason": "precomputed"}))
    with pytest.raises(DataError, match="precomputed; or set eval.translated_day_test=false"):
        add_translated_conditions(test_set, frames, root)


# --------------------------------------------------------------------------------------------------
# Claims
# --------------------------------------------------------------------------------------------------


def _table(values: dict[str, np.ndarray]) -> pd.DataFrame:
    """Per-image rows with the evaluate layout: day image ``i`` is frame ``d<i>`` of cluster ``day/<i // 3>``;
    ``night_translated`` holds the same frames and clusters, ``night`` frames of its own."""
    rows = []
    for cond, vals in values.items():
        prefix, cluster = ("n", "night") if cond == "night" else ("d", "day")
        rows += [{"frame_id": f"{prefix}{i}", "condition": cond, "cap_m": 60, "abs_rel": float(v), "a1": 0.8 - v,
                  "cluster": f"{cluster}/{i // 3}"} for i, v in enumerate(vals)]
    return pd.DataFrame(rows)


def test_claims_include_the_translated_variants_and_each_rows_transfer_gap():
    claims = {c.key: c for c in paper_claims(["night", "night_translated"], "day")}
    for key in ("translations_help", "sd_helps", "gcpa_helps", "full_best"):
        assert f"{key}_night" in claims and f"{key}_night_translated" in claims
    assert "day_trained_loses_night_translated" not in claims
    assert "test_time_translation_helps_night_translated" not in claims
    gaps = [k for k in claims if k.startswith("transfer_gap_")]
    assert gaps == [f"transfer_gap_night_{r}" for r in ("md2_day", "baseline", "with_sd", "with_gcpa", "full")]
    gap = claims["transfer_gap_night_full"].comparisons
    assert [(c.x, c.condition, c.than, c.paired) for c in gap] == [("full", "night", "night_translated", False)]
    assert "day test frames translated by the GAN" in claims["sd_helps_night_translated"].text
    nuscenes = paper_claims(["night", "day-rain", "night_translated", "day-rain_translated"], "day-clear")
    assert len({c.key for c in nuscenes}) == len(nuscenes)
    assert {"transfer_gap_day-rain_full", "gcpa_helps_day-rain_translated"} <= {c.key for c in nuscenes}
    assert [c.key for c in paper_claims(["night_translated"], "day") if c.key.startswith("transfer")] == []

    # L_sd helps by 0.02 on the translated frames and not at all at night; both rows have a 0.1 gap
    base = np.linspace(0.2, 0.3, 30)
    noise = np.repeat([0.003, -0.003, 0.002, -0.002, 0.001, -0.001, 0.0, 0.002, -0.002, 0.0], 3)  # sums to 0
    tables = {"baseline": _table({"day": base, "night": base + 0.15, "night_translated": base + 0.05}),
              "with_sd": _table({"day": base, "night": base + 0.15 + noise, "night_translated": base + 0.03 + noise})}
    results = {r.claim.key: r for r in evaluate_claims(list(claims.values()), tables, 60)}
    assert results["sd_helps_night_translated"].verdict == HOLDS
    assert results["sd_helps_night"].verdict == UNDECIDED
    (gap,) = results["transfer_gap_night_baseline"].results
    assert gap.estimate.mean == pytest.approx(0.10) and results["transfer_gap_night_baseline"].verdict == HOLDS
    assert results["transfer_gap_night_with_sd"].results[0].estimate.mean == pytest.approx(0.12)
    assert results["transfer_gap_night_full"].verdict == "not run"
