"""`promptmono gan translate-test`: a dataset's test images of one condition translated back to day (Table 1)."""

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


def translate_test(
    checkpoint: Annotated[
        Path, typer.Option(help="The GAN's target -> day generator (ours or an official latest_net_G_B.pth).")
    ],
    out: Annotated[Path, typer.Option(help="Output folder, replaced atomically (data/translated/test-time/D/T).")],
    dataset: DatasetOption = None,
    target: TargetOption = None,
    frames: FramesOption = None,
    batch_size: Annotated[
        Optional[int], typer.Option(help="Images per generator call (default: translation.translate_batch_size).")
    ] = None,
    metrics: MetricsOption = None,
    device: DeviceOption = "cpu",
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Translate the TEST targets of TARGET's condition (night, or day-rain for rain) back to day with the
    GAN's second generator G_B, at network size, with the same relative paths as in FRAMES, plus
    translated.json. Paper Table 1's "Monodepth2 + CycleGAN" row scores a day-trained model on these
    (`-S eval.test_time_translation=true`); nothing else reads them. With translation.source=precomputed
    there is no generator: the folder then holds only a translated.json saying so, and an evaluation that
    asks for test-time translation stops with that reason."""
    from pipeline.data.errors import DataError
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.translation import translate as tr
    from pipeline.translation.domains import condition_of
    from pipeline.translation.images import ImageError

    cfg = load(params, set_).translation
    batch = batch_size or cfg.translate_batch_size
    key = translation_key_or_fail(cfg, dataset, target)
    if frames is None:
        fail("--frames is required (the extracted frame folder of DATASET)")

    def progress(done: int, total: int) -> None:
        if done == total or done % 100 < batch:
            typer.echo(f"  {done}/{total}")

    try:
        df, _ = read_frames_or_fail(frames)
        condition = condition_of(target)
        record = {"dataset": dataset, "target": target, "key": key, "condition": condition}
        if cfg.source == "precomputed":
            summary = tr.record_unavailable(
                out, record, f"translation.source is 'precomputed': no {key} generator was trained, so there is "
                "no target -> day generator for test-time translation")
        else:
            summary = tr.translate_test_frames(checkpoint, frames, df, condition, out, record, batch, device,
                                               progress)
    except (CheckpointError, DataError, ImageError) as e:
        fail(str(e))
    write_metrics(metrics, summary)
    typer.echo(json.dumps(summary, indent=2, sort_keys=True))
