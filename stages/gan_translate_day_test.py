"""`promptmono gan translate-day-test`: a dataset's day test images translated to night / rain (the transfer gap)."""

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


def translate_day_test(
    checkpoint: Annotated[
        Path, typer.Option(help="The GAN's day -> target generator (ours or an official latest_net_G_A.pth).")
    ],
    out: Annotated[Path, typer.Option(help="Output folder, replaced atomically (data/translated/day-test/D/T).")],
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
    """Translate the day-clear TEST targets to TARGET's condition (night, or day-rain for rain) with the GAN's
    first generator G_A (the one that made the training translations), at network size, with the same
    relative paths as in FRAMES, plus translated.json listing their frame ids. With
    `eval.translated_day_test: true` evaluate scores them against the day frames' own GT as the condition
    `night_translated` (`day-rain_translated`), beside the rendered one. With that switch off (the default) or
    translation.source=precomputed (no generator) the folder holds only a translated.json saying why, and an
    evaluation that asks for the translated conditions stops with that reason."""
    from pipeline.data.errors import DataError
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.translation import translate as tr
    from pipeline.translation.domains import condition_of
    from pipeline.translation.images import ImageError

    loaded = load(params, set_)
    cfg = loaded.translation
    batch = batch_size or cfg.translate_batch_size
    key = translation_key_or_fail(cfg, dataset, target)
    if frames is None:
        fail("--frames is required (the extracted frame folder of DATASET)")

    def progress(done: int, total: int) -> None:
        if done == total or done % 100 < batch:
            typer.echo(f"  {done}/{total}")

    try:
        df, _ = read_frames_or_fail(frames)
        record = {"dataset": dataset, "target": target, "key": key, "condition": condition_of(target)}
        if not loaded.eval.translated_day_test:
            summary = tr.record_unavailable(
                out, record, "gan_translate_day_test ran with eval.translated_day_test=false and translated nothing: "
                "run it with eval.translated_day_test=true")
        elif cfg.source == "precomputed":
            summary = tr.record_unavailable(
                out, record, f"translation.source is 'precomputed': no {key} generator was trained, so there is "
                "no day -> target generator to translate the day test frames")
        else:
            summary = tr.translate_day_test_frames(checkpoint, frames, df, out, record, batch, device, progress)
    except (CheckpointError, DataError, ImageError) as e:
        fail(str(e))
    write_metrics(metrics, summary)
    typer.echo(json.dumps(summary, indent=2, sort_keys=True))
