"""`promptmono gan translate`: apply a day -> target generator to a frame manifest or a folder (Eq. 4)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import (
    DatasetOption,
    DeviceOption,
    FramesOption,
    MetricsOption,
    ParamsOption,
    SetOption,
    TargetOption,
    fail,
    load,
    read_frames_or_fail,
    translation_key_or_fail,
    write_metrics,
)


def translate(
    checkpoint: Annotated[
        Optional[Path],
        typer.Option(help="Generator state dict (ours or an official latest_net_G_A.pth / latest_net_G.pth)."),
    ] = None,
    dataset: DatasetOption = None,
    target: TargetOption = None,
    frames: FramesOption = None,
    out: Annotated[Optional[Path], typer.Option(help="Dataset mode: output folder (replaced atomically).")] = None,
    input: Annotated[Optional[Path], typer.Option("--input", help="Folder mode: a folder of PNG/JPEG images.")] = None,
    output: Annotated[Optional[Path], typer.Option(help="Folder mode: output folder (same relative paths).")] = None,
    batch_size: Annotated[
        Optional[int], typer.Option(help="Images per generator call (default: translation.translate_batch_size).")
    ] = None,
    metrics: MetricsOption = None,
    device: DeviceOption = "cpu",
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Apply a day -> target generator. Dataset mode (--dataset --target --frames --out): every day-clear
    train frame a training sample needs (targets and their neighbours), at network size, written with
    the same relative paths as in FRAMES, plus translated.json; with translation.source=precomputed the
    images are copied from `translation.precomputed_dir/DATASET/TARGET/` instead. Folder mode
    (--checkpoint --input --output): every image of a folder, at its own size."""
    from pipeline.data.errors import DataError
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.translation import translate as tr
    from pipeline.translation.domains import condition_of
    from pipeline.translation.images import ImageError

    cfg = load(params, set_).translation
    batch = batch_size or cfg.translate_batch_size

    def progress(done: int, total: int) -> None:
        if done == total or done % 100 < batch:
            typer.echo(f"  {done}/{total}")

    try:
        if input is not None or output is not None:
            if input is None or output is None or checkpoint is None:
                fail("folder mode needs --checkpoint, --input and --output")
            if any(v is not None for v in (dataset, target, frames, out)):
                fail("--input/--output translate a plain folder; drop --dataset/--target/--frames/--out")
            summary = tr.translate_folder(checkpoint, input, output, batch, device, progress)
        else:
            key = translation_key_or_fail(cfg, dataset, target)
            if frames is None or out is None:
                fail("dataset mode needs --frames and --out (or use --input/--output for a plain folder)")
            df, _ = read_frames_or_fail(frames)
            record = {"dataset": dataset, "target": target, "key": key, "condition": condition_of(target)}
            if cfg.source == "precomputed":
                src = Path(cfg.precomputed_dir) / dataset / target
                summary = tr.copy_precomputed(src, frames, df, out, record)
            else:
                if checkpoint is None:
                    fail("--checkpoint is required (translation.source is 'train')")
                summary = tr.translate_frames(checkpoint, frames, df, out, record, batch, device, progress)
    except (CheckpointError, DataError, ImageError) as e:
        fail(str(e))
    write_metrics(metrics, summary)
    typer.echo(json.dumps(summary, indent=2, sort_keys=True))
