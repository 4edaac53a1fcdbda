"""Shared fixtures: the `tiny` synthetic world and its products, each built once per test run.

Under pytest-xdist every worker process has a session of its own, so a session fixture alone would build
its product once per worker. `built_once` builds it instead in a folder that all workers of the run share,
under a file lock: the first worker that needs it builds it, the others wait for it and read it. Shared
products are read-only for the tests; a test that writes into one works on its own copy.

Each worker also gets an equal share of the CPUs for torch (two workers on two cores: one thread each), set
again before every test because the stages under test set their own thread counts.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
from pathlib import Path
from typing import Callable

#: this process's share of the CPUs when pytest-xdist runs the tests in several worker processes
WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
THREADS = max(1, len(os.sched_getaffinity(0)) // WORKERS) if hasattr(os, "sched_getaffinity") else 1
if WORKERS > 1:
    os.environ.setdefault("OMP_NUM_THREADS", str(THREADS))  # before numpy and torch load: the
    # worker's own BLAS/OpenMP pools and those of the stage processes it starts then have the same size (trees
    # rendered beside BLAS pools of other sizes were seen to differ in their lidar bytes)

import pytest  # noqa: E402
import torch  # noqa: E402
from filelock import FileLock  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"


@pytest.fixture(autouse=True)
def _torch_threads() -> None:
    torch.set_num_threads(THREADS)


def _shared_root(tmp_path_factory) -> Path:
    """The folder every worker of this test run shares: the run's base temporary folder (under xdist each
    worker's base folder is a subfolder of it)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def built_once(tmp_path_factory, name: str, build: Callable[[Path], None]) -> Path:
    """`<shared root>/shared/<name>`, built by `build(folder)` in the first process of the run that asks for
    it (a failed build leaves nothing, so the next one that asks tries again and fails the same way)."""
    root = _shared_root(tmp_path_factory) / "shared"
    root.mkdir(exist_ok=True)
    folder, done = root / name, root / f"{name}.done"
    with FileLock(str(root / f"{name}.lock")):
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            try:
                build(folder)
            except BaseException:
                shutil.rmtree(folder, ignore_errors=True)
                raise
            done.touch()
    return folder


@pytest.fixture(scope="session")
def build_shared(tmp_path_factory) -> Callable[[str, Callable[[Path], None]], Path]:
    """`build_shared(name, build)`: `built_once` for a test module's own expensive product (a training run),
    so that the workers that run that module's tests share one."""
    return functools.partial(built_once, tmp_path_factory)


@pytest.fixture(scope="session")
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="session")
def tiny_tree(tmp_path_factory) -> Path:
    """`promptmono synth --profile tiny --preview` into a temporary directory."""

    def build(folder: Path) -> None:
        from stages.cli import app

        result = CliRunner().invoke(
            app, ["synth", "--out", str(folder / "tiny"), "--profile", "tiny", "--preview", "--params", str(PARAMS)]
        )
        assert result.exit_code == 0, result.output

    return built_once(tmp_path_factory, "synth", build) / "tiny"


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
    """Extracted tiny RobotCar frames (default extraction config, setting M, 2 workers), stand-in night
    translations (copies) and the pair manifest; `summary` is what `run_extract` returned."""

    def build(root: Path) -> None:
        from pipeline.config import PairsDatasetConfig, RobotCarExtractConfig
        from pipeline.data.manifest import read_frames
        from pipeline.data.pairs import build_pairs, write_pairs
        from pipeline.data.robotcar.extract import run_extract
        from pipeline.translation.translate import copy_precomputed

        frames = root / "interim" / "robotcar"
        summary = run_extract(RobotCarExtractConfig(), tiny_tree / "robotcar", "M", frames, workers=2,
                              progress=False)
        (root / "extract_summary.json").write_text(json.dumps(summary))
        df, meta = read_frames(frames / "frames.parquet")
        translated = root / "translated" / "robotcar"
        record = {"dataset": "robotcar", "target": "night", "key": "robotcar-night", "condition": "night"}
        copy_precomputed(frames, frames, df, translated / "night", record)
        cfg = PairsDatasetConfig({"identity": 1.0, "night": 1.0})
        table, pmeta = build_pairs(df, frames, translated, cfg, "robotcar", 0, meta)
        write_pairs(root / "robotcar.parquet", table, pmeta)

    from pipeline.data.manifest import read_frames

    root = built_once(tmp_path_factory, "robotcar_inputs", build)
    frames = root / "interim" / "robotcar"
    df, _ = read_frames(frames / "frames.parquet")
    summary = json.loads((root / "extract_summary.json").read_text())
    return {"frames": frames, "pairs": root / "robotcar.parquet", "df": df, "root": root, "summary": summary,
            "translated": root / "translated" / "robotcar"}


@pytest.fixture(scope="session")
def tiny_nuscenes(tiny_tree, tmp_path_factory) -> dict:
    """Extracted tiny nuScenes frames (default extraction config, 2 workers); `summary` is what
    `run_extract` returned."""

    def build(root: Path) -> None:
        from pipeline.config import NuScenesExtractConfig
        from pipeline.data.nuscenes.extract import run_extract

        summary = run_extract(NuScenesExtractConfig(), tiny_tree / "nuscenes", root / "nuscenes", workers=2,
                              progress=False)
        (root / "extract_summary.json").write_text(json.dumps(summary))

    root = built_once(tmp_path_factory, "nuscenes_frames", build)
    return {"frames": root / "nuscenes", "summary": json.loads((root / "extract_summary.json").read_text())}


def write_untrained_model(path: Path, size: tuple[int, int]) -> Path:
    """A ``model.pt`` of an untrained default DepthNet (seed 0) for RobotCar at network ``size`` [W, H], in the
    layout ``promptmono train`` writes: evaluation tests score it without training one."""
    from pipeline.config import ModelConfig, to_dict
    from pipeline.models.depth_net import DepthNet

    torch.manual_seed(0)
    cfg = ModelConfig()
    torch.save({"format": "promptmono-depth/1", "dataset": "robotcar", "size": list(size),
                "depth": DepthNet(cfg).state_dict(), "pose": None,
                "params": {"model": to_dict(cfg), "train": {"data": "translated", "profile": "tiny"},
                           "pose": {"source": "gt"}},
                "steps": 0}, path)
    return path
