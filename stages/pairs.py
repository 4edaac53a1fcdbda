"""`promptmono pairs`: the easy/hard pair manifest the depth trainer reads (paper §3.2.1)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from stages.common import MetricsOption, ParamsOption, SetOption, fail, load, write_metrics


def pairs(
    dataset: Annotated[str, typer.Option(help="robotcar | nuscenes.")],
    frames: Annotated[Path, typer.Option(help="Frame folder of `promptmono extract` (frames.parquet + images/).")],
    translated: Annotated[
        Path, typer.Option(help="Folder holding one `promptmono gan translate` output per condition (CONDITION/).")
    ],
    out: Annotated[Path, typer.Option(help="Pair manifest to write (parquet, atomically).")],
    metrics: MetricsOption = None,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """One row per training sample (day-clear train target with both neighbours): target and source ids,
    easy (day) image paths, the translated hard image paths per condition, intrinsics and velocity
    data; the hard-view distribution (`pairs.DATASET.hard_views`) and seed go into the metadata.
    Validated on build: every referenced file exists, ids resolve, K is positive."""
    from pipeline.config import ConfigError
    from pipeline.data.errors import DataError
    from pipeline.data.manifest import ManifestError, read_frames
    from pipeline.data.pairs import build_pairs, write_pairs

    cfg = load(params, set_).pairs
    try:
        df, frames_meta = read_frames(frames / "frames.parquet")
        table, meta = build_pairs(df, frames, translated, cfg.of(dataset), dataset, cfg.seed, frames_meta)
    except (ConfigError, DataError, ManifestError) as e:
        fail(str(e))
    write_pairs(out, table, meta)
    typer.echo(f"wrote {out}: {len(table)} samples, hard views {json.dumps(meta['hard_views'])}")
    write_metrics(metrics, {"samples": len(table), "hard_views": meta["hard_views"]})
