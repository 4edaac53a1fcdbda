"""`promptmono show-metrics`: print the pipeline's metric files as readable tables."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def _flatten(obj, prefix=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, list) and len(obj) > 8:
        yield prefix, f"[{len(obj)} items]"
    else:
        yield prefix, obj


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.5g}"
    return str(v)


def show_metrics(
    directory: Annotated[Path, typer.Option("--dir", help="Folder of metric JSON files (DVC metrics).")] = Path(
        "metrics"
    ),
    depth: Annotated[
        bool, typer.Option("--depth", help="Only the depth tables of DIR/<dataset>.json (what `make demo` ends with).")
    ] = False,
    timings: Annotated[
        bool,
        typer.Option(
            "--timings",
            help="Only the wall time of every stage in LOCK, read from the `stage_seconds` of its metric files "
            "(interpreter start-up and DVC's own hashing/caching are not included).",
        ),
    ] = False,
    lock: Annotated[Path, typer.Option(help="dvc.lock that names each stage's metric files (with --timings).")] = Path(
        "dvc.lock"
    ),
) -> None:
    """Print every metrics/**/*.json as key/value lines, or with --depth the per-condition depth tables, or
    with --timings the stage wall-time table."""
    if timings:
        import yaml

        from pipeline.evaluation.tables import stage_timings, timings_table

        if not lock.is_file():
            typer.secho(f"error: {lock}: no dvc.lock (run `dvc repro` first)", fg="red", err=True)
            raise typer.Exit(1)

        def read_json(path: str):
            p = lock.parent / path
            return json.loads(p.read_text()) if p.is_file() else None

        typer.echo(timings_table(stage_timings(yaml.safe_load(lock.read_text()) or {}, read_json)))
        return
    if depth:
        from pipeline.evaluation.tables import depth_table

        found = [directory / f"{d}.json" for d in ("robotcar", "nuscenes") if (directory / f"{d}.json").is_file()]
        if not found:
            typer.secho(f"error: {directory}: no robotcar.json / nuscenes.json (run `dvc repro`)", fg="red", err=True)
            raise typer.Exit(1)
        for path in found:
            typer.echo(depth_table(path.stem, json.loads(path.read_text())) + "\n")
        return
    files = sorted(directory.rglob("*.json"))
    if not files:
        typer.secho(f"error: {directory}: no metric files yet (run `dvc repro` first)", fg="red", err=True)
        raise typer.Exit(1)
    for path in files:
        rows = list(_flatten(json.loads(path.read_text())))
        width = max(len(k) for k, _ in rows)
        typer.echo(f"\n== {path} ==")
        for k, v in rows:
            typer.echo(f"  {k.ljust(width)}  {_fmt(v)}")
