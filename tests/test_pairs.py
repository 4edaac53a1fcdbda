"""Pair manifests (`promptmono pairs`), the sample definition and the per-minibatch hard-view draw."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from pipeline.config import ConfigError, PairsDatasetConfig
from pipeline.data.manifest import FRAME_COLUMNS, pose_column, read_frames, write_frames
from pipeline.data.pairs import PAIR_COLUMNS, PairsError, balanced_views, build_pairs, read_pairs, write_pairs
from pipeline.data.samples import frames_to_translate, sample_rows
from pipeline.translation.translate import copy_precomputed
from tests.conftest import PARAMS

UNIFORM3 = PairsDatasetConfig({"identity": 1.0, "night": 1.0, "rain": 1.0})


def _translate_by_copy(frames: Path, df: pd.DataFrame, translated: Path, dataset: str, targets) -> None:
    """Stand-in translations (copies of the day images) with a real translated.json."""
    for t in targets:
        record = {"dataset": dataset, "target": t, "key": f"{dataset}-{t}", "condition": t}
        copy_precomputed(frames, frames, df, translated / t, record)


@pytest.fixture(scope="module")
def nuscenes(tiny_nuscenes, tmp_path_factory):
    root = tmp_path_factory.mktemp("pairs")
    frames = tiny_nuscenes["frames"]  # the session's extraction (read-only)
    df, meta = read_frames(frames / "frames.parquet")
    translated = root / "translated" / "nuscenes"
    _translate_by_copy(frames, df, translated, "nuscenes", ("night", "rain"))
    return frames, translated, df, meta


def _robotcar_like(root: Path) -> tuple[Path, pd.DataFrame]:
    """A RobotCar-shaped manifest: one day run of 5 frames (targets 1..3), no md4all flag, 512x256."""
    rows = []
    ts = [1418132462000000 + i * 62500 for i in range(5)]
    for i, t in enumerate(ts):
        image = f"images/2014-12-09-13-21-02/{t}.png"
        (root / image).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / image), np.full((256, 512, 3), 40 * i, np.uint8))
        inner = 0 < i < 4
        rows.append({
            "dataset": "robotcar", "sequence": "2014-12-09-13-21-02", "condition": "day-clear", "split": "train",
            "frame_id": str(t), "timestamp_us": t, "chunk": 1, "role": "target" if inner else "neighbour",
            "image": image, "prev_id": str(ts[i - 1]) if inner else None, "next_id": str(ts[i + 1]) if inner else None,
            "fx": 494.6, "fy": 494.6, "cx": 255.5, "cy": 127.5, "width": 512, "height": 256, "gt_depth": None,
            "T_world_cam": pose_column(np.eye(4)[None])[0], "translation_prev_m": 0.6 if inner else None,
            "translation_next_m": 0.6 if inner else None, "speed_mps": 9.6, "md4all_train": None,
        })
    df = pd.DataFrame(rows, columns=list(FRAME_COLUMNS))
    write_frames(root / "frames.parquet", df, {"dataset": "robotcar"})
    return root, read_frames(root / "frames.parquet")[0]


# --------------------------------------------------------------------------------------------------
# Samples and the hard-view draw
# --------------------------------------------------------------------------------------------------


def test_samples_are_moving_day_targets_with_both_neighbours(nuscenes):
    _, _, df, _ = nuscenes
    samples = sample_rows(df)
    assert len(samples) and set(samples["condition"]) == {"day-clear"} and set(samples["split"]) == {"train"}
    assert samples["md4all_train"].all() and samples["prev_id"].notna().all() and samples["next_id"].notna().all()
    needed = frames_to_translate(df)
    ids = set(samples["frame_id"]) | set(samples["prev_id"]) | set(samples["next_id"])
    assert set(needed["frame_id"]) == ids and needed["image"].is_monotonic_increasing


def test_md4all_flag_false_drops_a_target_and_null_keeps_it(tmp_path):
    _, df = _robotcar_like(tmp_path)
    assert len(sample_rows(df)) == 3  # null flag (RobotCar): kept
    df.loc[df["frame_id"] == df["frame_id"].iloc[2], "md4all_train"] = False
    assert len(sample_rows(df)) == 2


def test_balanced_views_fill_each_minibatch_evenly():
    rng = np.random.default_rng(0)
    probs = UNIFORM3.probabilities()
    for _ in range(50):
        counts = Counter(balanced_views(16, probs, rng))
        assert sum(counts.values()) == 16 and all(counts[v] in (5, 6) for v in probs)
    halves = Counter(balanced_views(16, {"identity": 0.5, "night": 0.5}, rng))
    assert halves == {"identity": 8, "night": 8}
    total = Counter(v for _ in range(400) for v in balanced_views(5, {"identity": 0.75, "night": 0.25}, rng))
    assert total["night"] / 2000 == pytest.approx(0.25, abs=0.02)
    a = balanced_views(16, probs, np.random.default_rng(7))
    assert a == balanced_views(16, probs, np.random.default_rng(7))  # seeded


# --------------------------------------------------------------------------------------------------
# Building and validating
# --------------------------------------------------------------------------------------------------


def test_pairs_stage_writes_a_valid_manifest(runner, nuscenes, tmp_path):
    from stages.cli import app

    frames, translated, df, _ = nuscenes
    out = tmp_path / "pairs" / "nuscenes.parquet"
    result = runner.invoke(app, ["pairs", "--dataset", "nuscenes", "--frames", str(frames), "--translated",
                                 str(translated), "--out", str(out), "--params", str(PARAMS)])
    assert result.exit_code == 0, result.output
    pairs, meta = read_pairs(out)
    assert tuple(pairs.columns) == PAIR_COLUMNS and len(pairs) == len(sample_rows(df))
    for col in [c for c in PAIR_COLUMNS if c.startswith(("easy_", "hard_"))]:
        assert all(Path(p).is_file() for p in pairs[col]), col
    assert pairs["easy_target"].iloc[0].startswith(frames.as_posix())
    assert pairs["hard_rain_target"].iloc[0].startswith((translated / "rain").as_posix())
    first = pairs.iloc[0]
    row = df.set_index("frame_id").loc[first["target_id"]]
    assert first["prev_id"] == row["prev_id"] and first["fx"] == row["fx"] > 0
    assert first["translation_next_m"] == pytest.approx(row["translation_next_m"])
    assert meta["conditions"] == ["night", "rain"] and meta["seed"] == 0
    assert meta["hard_views"] == pytest.approx({"identity": 1 / 3, "night": 1 / 3, "rain": 1 / 3})
    assert meta["translations"]["night"]["dataset"] == "nuscenes"
    before = out.read_bytes()
    assert runner.invoke(app, ["pairs", "--dataset", "nuscenes", "--frames", str(frames), "--translated",
                               str(translated), "--out", str(out), "--params", str(PARAMS)]).exit_code == 0
    assert out.read_bytes() == before  # reproducible bytes


def test_robotcar_pairs_have_no_rain(tmp_path):
    frames, df = _robotcar_like(tmp_path / "interim")
    translated = tmp_path / "translated"
    _translate_by_copy(frames, df, translated, "robotcar", ("night",))
    cfg = PairsDatasetConfig({"identity": 1.0, "night": 1.0})
    pairs, meta = build_pairs(df, frames, translated, cfg, "robotcar", 0)
    assert len(pairs) == 3 and pairs["hard_rain_target"].isna().all() and pairs["hard_night_next"].notna().all()
    assert meta["conditions"] == ["night"] and meta["hard_views"] == {"identity": 0.5, "night": 0.5}
    write_pairs(tmp_path / "p.parquet", pairs, meta)
    back, meta_back = read_pairs(tmp_path / "p.parquet")
    assert back["hard_rain_target"].isna().all() and meta_back == json.loads(json.dumps(meta))
    with pytest.raises(PairsError, match="translation folder"):  # asking RobotCar for rain
        build_pairs(df, frames, translated, UNIFORM3, "robotcar", 0)


def test_a_missing_translated_image_is_named(nuscenes, tmp_path):
    frames, translated, df, _ = nuscenes
    broken = tmp_path / "translated"
    shutil.copytree(translated, broken)
    victim = frames_to_translate(df)["image"].iloc[0]
    (broken / "night" / victim).unlink()
    with pytest.raises(PairsError, match=r"hard_night images: 1 referenced files do not exist") as e:
        build_pairs(df, frames, broken, UNIFORM3, "nuscenes", 0)
    assert victim in str(e.value)


def test_translation_folder_checks(nuscenes, tmp_path):
    frames, translated, df, _ = nuscenes
    broken = tmp_path / "translated"
    shutil.copytree(translated, broken)
    (broken / "rain" / "translated.json").write_text(json.dumps({"dataset": "robotcar", "target": "rain"}))
    with pytest.raises(PairsError, match="expected dataset 'nuscenes' target 'rain'"):
        build_pairs(df, frames, broken, UNIFORM3, "nuscenes", 0)
    (broken / "rain" / "translated.json").unlink()
    with pytest.raises(PairsError, match="promptmono gan translate --dataset nuscenes --target rain"):
        build_pairs(df, frames, broken, UNIFORM3, "nuscenes", 0)


def test_bad_ids_intrinsics_and_views_are_refused(nuscenes):
    frames, translated, df, _ = nuscenes
    target = sample_rows(df)["frame_id"].iloc[0]
    dangling = df.copy()
    dangling.loc[dangling["frame_id"] == target, "prev_id"] = "no-such-token"
    with pytest.raises(PairsError, match="prev_id of 1 samples names no frame"):
        build_pairs(dangling, frames, translated, UNIFORM3, "nuscenes", 0)
    bad_k = df.copy()
    bad_k.loc[bad_k["frame_id"] == target, "fx"] = 0.0
    with pytest.raises(PairsError, match=f"non-positive or missing intrinsics for targets \\['{target}'\\]"):
        build_pairs(bad_k, frames, translated, UNIFORM3, "nuscenes", 0)
    with pytest.raises(ConfigError, match="unknown view\\(s\\) \\['snow'\\]"):  # refused when params are read
        PairsDatasetConfig({"identity": 1.0, "snow": 1.0})
    with pytest.raises(PairsError, match="no samples"):
        build_pairs(df[df["condition"] != "day-clear"], frames, translated, UNIFORM3, "nuscenes", 0)


def test_pairs_cli_errors_are_one_line(runner, nuscenes, tmp_path):
    from stages.cli import app

    frames, translated, _, _ = nuscenes
    result = runner.invoke(app, ["pairs", "--dataset", "nuscenes", "--frames", str(tmp_path / "none"),
                                 "--translated", str(translated), "--out", str(tmp_path / "p.parquet"),
                                 "--params", str(PARAMS)])
    assert result.exit_code == 1 and "no frame manifest here" in result.output
    result = runner.invoke(app, ["pairs", "--dataset", "nuscenes", "--frames", str(frames), "--translated",
                                 str(translated), "--out", str(tmp_path / "p.parquet"), "--params", str(PARAMS),
                                 "--set", "pairs.nuscenes.hard_views={identity: -1}"])
    assert result.exit_code == 2 and "hard_views.identity: -1.0 is out of range; allowed: >= 0" in result.output


def test_pairs_on_the_robotcar_extractor_output(runner, tiny_robotcar, tmp_path):
    """The real RobotCar manifest (tiny synthetic tree) -> night translations -> pairs, through the CLI."""
    from stages.cli import app

    frames = tiny_robotcar["frames"]  # the session's extraction (read-only)
    df, _ = read_frames(frames / "frames.parquet")
    _translate_by_copy(frames, df, tmp_path / "translated" / "robotcar", "robotcar", ("night",))
    out = tmp_path / "robotcar.parquet"
    result = runner.invoke(app, ["pairs", "--dataset", "robotcar", "--frames", str(frames), "--translated",
                                 str(tmp_path / "translated" / "robotcar"), "--out", str(out), "--params", str(PARAMS)])
    assert result.exit_code == 0, result.output
    pairs, meta = read_pairs(out)
    assert len(pairs) == len(sample_rows(df)) > 0 and meta["conditions"] == ["night"]
    assert pairs["hard_rain_target"].isna().all() and (pairs["width"] == 512).all()
    assert pairs["translation_next_m"].notna().all()
