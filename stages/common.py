"""Options and error handling shared by every stage command."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from pipeline.config import ConfigError, Params, load_params

ParamsOption = Annotated[
    Path, typer.Option("--params", help="params.yaml to read (the single source of configuration).")
]
SetOption = Annotated[
    Optional[list[str]],
    typer.Option(
        "--set", help="Override a param, e.g. --set synth.seed=3 (same syntax as dvc exp run -S). " "Repeatable."
    ),
]

# Shared by the GAN commands (gan train / gan translate).
DatasetOption = Annotated[Optional[str], typer.Option(help="robotcar | nuscenes (an entry of translation.targets).")]
TargetOption = Annotated[Optional[str], typer.Option(help="night | rain (an entry of translation.targets).")]
FramesOption = Annotated[
    Optional[Path], typer.Option(help="Frame folder written by `promptmono extract` (frames.parquet + images/).")
]
MetricsOption = Annotated[Optional[Path], typer.Option(help="Also write the summary (timings, figures) here (JSON).")]
DeviceOption = Annotated[
    str, typer.Option(envvar="PROMPTMONO_DEVICE", help="torch device (cpu, cuda, cuda:1). Machine-local.")
]
# Shared by train / evaluate / predict: "auto" picks CUDA when it is available.
AutoDeviceOption = Annotated[
    str, typer.Option(envvar="PROMPTMONO_DEVICE", help="auto (CUDA when available) | cpu | cuda | cuda:N.")
]


def load(params: Path, overrides: Optional[list[str]]) -> Params:
    """Load params or exit with a one-line error that names the key and the fix."""
    try:
        return load_params(params, overrides or ())
    except ConfigError as e:
        typer.secho(f"error: {e}", fg=typer.colors.RED, err=True)
        raise typer.Exit(2) from None


def fail(message: str) -> None:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(1)


def write_metrics(path: Optional[Path], summary: dict) -> None:
    """Write a stage's summary (timings, figures) as JSON when ``--metrics PATH`` was given, with
    ``stage_seconds``: the command's wall time so far (imports included; interpreter start-up and DVC's
    own hashing and caching are not)."""
    if path is not None:
        import json
        import time

        from pipeline.utils.atomic import atomic_write_text
        from stages import STARTED

        summary = dict(summary) | {"stage_seconds": round(time.perf_counter() - STARTED, 2)}
        atomic_write_text(path, json.dumps(summary, indent=2, sort_keys=True) + "\n")


def stage_defaults_or_fail(stage: str, dataset: str, given: dict, required: tuple[str, ...]) -> dict:
    """``given`` (option -> value) with the options left out taken from dvc.yaml's stage ``stage@dataset``
    (stages/stage_defaults.py), or a one-line error naming the required options still missing."""
    from stages.stage_defaults import StageDefaultsError, with_stage_defaults

    try:
        return with_stage_defaults(stage, dataset, given, required)
    except StageDefaultsError as e:
        fail(str(e))


def read_frames_or_fail(frames: Path):
    """``(frames.parquet table, metadata)`` of a frame folder, or a one-line error."""
    from pipeline.data.manifest import ManifestError, read_frames

    try:
        return read_frames(frames / "frames.parquet")
    except ManifestError as e:
        fail(str(e))


def translation_key_or_fail(cfg, dataset: Optional[str], target: Optional[str]) -> str:
    """The ``translation.targets`` key of (dataset, target), or a one-line error."""
    if not dataset or not target:
        fail("--dataset and --target are required (or --input/--output for a plain folder)")
    try:
        return cfg.target_key(dataset, target)
    except ConfigError as e:
        fail(str(e))
