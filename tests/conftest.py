"""Shared fixtures: one real `tiny` synthetic tree per test session (generated through the CLI)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"


@pytest.fixture(scope="session")
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="session")
def tiny_tree(tmp_path_factory) -> Path:
    """`promptmono synth --profile tiny --preview` into a temporary directory."""
    from stages.cli import app

    out = tmp_path_factory.mktemp("synth") / "tiny"
    result = CliRunner().invoke(
        app, ["synth", "--out", str(out), "--profile", "tiny", "--preview", "--params", str(PARAMS)]
    )
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="session")
def tiny_summary(tiny_tree) -> dict:
    return json.loads((tiny_tree / "synthetic_summary.json").read_text())


# A tiny training profile (the CLI's --set syntax): 64x32 images, 2 epochs of 3 steps of batch 2.
TINY_TRAIN = [
    "--set", "train.profile=tiny",
    "--set", "train.profiles.tiny={size: {robotcar: [96, 64], nuscenes: [96, 64]}, epochs: 2, batch_size: 2, "
    "steps_per_epoch: 3, final_epochs: 1, checkpoint_every: 2, log_every: 1, preview_every: 3}",
    "--set", "pose.source=gt",
    "--set", "train.workers=0",
    "--set", "train.threads=1",
]


@pytest.fixture(scope="session")
def tiny_robotcar(tiny_tree, tmp_path_factory) -> dict:
    """Extracted tiny RobotCar frames, stand-in night translations (copies) and the pair manifest."""
    from pipeline.config import PairsDatasetConfig, RobotCarExtractConfig
    from pipeline.data.manifest import read_frames
    from pipeline.data.pairs import build_pairs, write_pairs
    from pipeline.data.robotcar.extract import run_extract
    from pipeline.translation.translate import copy_precomputed

    root = tmp_path_factory.mktemp("train_inputs")
    frames = root / "interim" / "robotcar"
    run_extract(RobotCarExtractConfig(), tiny_tree / "robotcar", "M", frames, workers=1, progress=False)
    df, meta = read_frames(frames / "frames.parquet")
    translated = root / "translated" / "robotcar"
    record = {"dataset": "robotcar", "target": "night", "key": "robotcar-night", "condition": "night"}
    copy_precomputed(frames, frames, df, translated / "night", record)
    cfg = PairsDatasetConfig({"identity": 1.0, "night": 1.0})
    table, pmeta = build_pairs(df, frames, translated, cfg, "robotcar", 0, meta)
    write_pairs(root / "robotcar.parquet", table, pmeta)
    return {"frames": frames, "pairs": root / "robotcar.parquet", "df": df, "root": root}
