"""`promptmono extract robotcar|nuscenes`: raw dataset trees (real or synthetic) -> frame manifests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from pipeline.config import to_dict
from stages.common import MetricsOption, ParamsOption, SetOption, fail, load, write_metrics

app = typer.Typer(
    help="Extract train/test frames, intrinsics, poses and test ground truth from a raw dataset tree "
    "into OUT/frames.parquet, OUT/images/, OUT/gt/ and OUT/summary.json.",
    no_args_is_help=True,
)

RootOption = Annotated[Optional[Path], typer.Option(help="Raw dataset root (default: extract.<dataset>.root).")]
OutOption = Annotated[Path, typer.Option(help="Output folder (replaced atomically on success).")]
WorkersOption = Annotated[Optional[int], typer.Option(help="Worker processes (default: extract.<dataset>.workers).")]
SkipOption = Annotated[
    bool, typer.Option(help="Drop frames whose raw files are missing or corrupt and list them in summary.json "
                       "instead of failing (default: extract.<dataset>.skip_corrupt, so DVC can set it with -S).")
]


def _result_params(cfg) -> dict:
    """The params that shape the output (not where the tree is mounted, not the worker count)."""
    return {k: v for k, v in to_dict(cfg).items() if k not in ("root", "workers", "skip_corrupt")}


def _metrics(summary: dict) -> dict:
    """The DVC metrics of an extraction: counts per split x condition, skipped files and timing."""
    keys = ("counts", "seconds", "frames_per_second", "workers")
    checks = summary.get("published_counts", {}).get("checks", [])
    return {k: summary[k] for k in keys if k in summary} | {"skipped_files": len(summary.get("skipped", [])),
                                                            "published_count_mismatches": sum(not c["matches"]
                                                                                              for c in checks)}


def _print_summary(summary: dict) -> None:
    counts = summary.get("counts", {})
    typer.echo(json.dumps(counts, indent=2, sort_keys=True))
    extra = {k: summary[k] for k in ("seconds", "frames_per_second") if k in summary}
    if extra:
        typer.echo(json.dumps(extra))
    if summary.get("skipped"):
        typer.secho(f"skipped {len(summary['skipped'])} corrupt files (see summary.json)", fg="yellow")
    _print_count_warnings(summary)


def _print_count_warnings(summary: dict) -> None:
    """Every split whose count differs from the published one (summary.json: published_counts)."""
    for line in summary.get("published_counts", {}).get("warnings", []):
        typer.secho(f"warning: {line}", fg="yellow", err=True)


@app.command("robotcar")
def robotcar(
    out: OutOption,
    root: RootOption = None,
    setting: Annotated[
        Optional[str], typer.Option(help="Crop/size setting: M (ADDS), Mstar (RNW/STEPS), paper.")
    ] = None,
    workers: WorkersOption = None,
    skip_corrupt: SkipOption = False,
    metrics: MetricsOption = None,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Oxford RobotCar `stereo/left`: demosaic (GBRG) + LUT undistortion + crop/resize, static-frame
    filtering, train triplets from the training chunks, test frames from the test chunk, and test
    ground truth accumulated from `lms_front` scans (or read from released GT)."""
    from pipeline.config import ConfigError
    from pipeline.data.errors import DataError
    from pipeline.data.robotcar.extract import format_summary, run_extract

    p = load(params, set_)
    cfg = p.extract.robotcar
    setting = setting or cfg.setting
    if setting not in cfg.settings:
        fail(f"--setting {setting!r}: unknown; defined in extract.robotcar.settings: {sorted(cfg.settings)}")
    try:
        summary = run_extract(
            cfg,
            Path(root or cfg.root),
            setting,
            out,
            workers or cfg.workers,
            skip_corrupt or cfg.skip_corrupt,
            params_used=_result_params(cfg),
        )
    except (DataError, ConfigError) as e:
        fail(str(e))
    typer.echo(format_summary(summary))
    _print_count_warnings(summary)
    write_metrics(metrics, _metrics(summary))


@app.command("nuscenes")
def nuscenes(
    out: OutOption,
    root: RootOption = None,
    workers: WorkersOption = None,
    skip_corrupt: SkipOption = False,
    metrics: MetricsOption = None,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """nuScenes CAM_FRONT (devkit, official train/val scenes): keyframes with their camera
    neighbours, conditions from scene descriptions, the md4all depth-training subset, per-frame
    intrinsics at 576x320, and LIDAR_TOP ground truth for the val keyframes."""
    from pipeline.config import ConfigError
    from pipeline.data.errors import DataError
    from pipeline.data.nuscenes.extract import run_extract

    p = load(params, set_)
    cfg = p.extract.nuscenes
    try:
        summary = run_extract(
            cfg, Path(root or cfg.root), out, workers or cfg.workers, skip_corrupt or cfg.skip_corrupt,
            params_used=_result_params(cfg)
        )
    except (DataError, ConfigError) as e:
        fail(str(e))
    _print_summary(summary)
    write_metrics(metrics, _metrics(summary))


index_app = typer.Typer(
    help="Write a small fingerprint of a raw tree (content of its timestamps, poses, tables, camera models, "
    "test lists; names and sizes of its image and LiDAR folders). The extract stages depend on it instead of the "
    "raw root, so DVC never hashes the images themselves (pipeline/data/raw_index.py).",
    no_args_is_help=True,
)
app.add_typer(index_app, name="index")
IndexOutOption = Annotated[Path, typer.Option(help="Index JSON to write (atomically).")]


def _write_index(out: Path, index: dict, started: float) -> None:
    import time

    from pipeline.utils.atomic import atomic_write_text

    atomic_write_text(out, json.dumps(index, indent=1, sort_keys=True) + "\n")
    blobs = [b for b in _blob_entries(index) if not b.get("absent")]
    files, size = sum(b["files"] for b in blobs), sum(b["bytes"] for b in blobs)
    typer.echo(f"wrote {out}: {files} blob files ({size / 1e9:.2f} GB) by name and size, "
               f"in {time.perf_counter() - started:.1f} s")


def _blob_entries(index: dict) -> list[dict]:
    if index["dataset"] == "robotcar":
        return [b for run in index["runs"].values() for b in run["blobs"].values()]
    return list(index["blobs"].values())


@index_app.command("robotcar")
def index_robotcar(
    out: IndexOutOption,
    root: RootOption = None,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """The index of the RobotCar root for extract.robotcar.runs, with the test lists, mappings, released GT and
    ADDS release folders the params name."""
    import time

    from pipeline.data.raw_index import external_paths, robotcar_index

    started = time.perf_counter()
    cfg = load(params, set_).extract.robotcar
    root = Path(root or cfg.root)
    if not root.is_dir():
        fail(f"{root}: expected the RobotCar root (extract.robotcar.root), got no such directory")
    external = external_paths([cfg.test_list, cfg.adds_mapping, cfg.released_gt, cfg.adds_release])
    _write_index(out, robotcar_index(root, cfg.runs, external), started)


@index_app.command("nuscenes")
def index_nuscenes(
    out: IndexOutOption,
    root: RootOption = None,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """The index of the nuScenes dataroot: the version's tables by content, the CAM_FRONT / LIDAR_TOP / maps
    folders by names and sizes."""
    import time

    from pipeline.data.raw_index import nuscenes_index

    started = time.perf_counter()
    cfg = load(params, set_).extract.nuscenes
    root = Path(root or cfg.root)
    if not root.is_dir():
        fail(f"{root}: expected the nuScenes dataroot (extract.nuscenes.root), got no such directory")
    _write_index(out, nuscenes_index(root, cfg.version), started)
