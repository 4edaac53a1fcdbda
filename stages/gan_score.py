"""`promptmono gan score`: a trained CycleGAN against paired renders of the same frames (the translation score)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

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


def score(
    model: Annotated[Path, typer.Option(help="The GAN folder (models/cyclegan/KEY: both generators).")],
    paired: Annotated[Path, typer.Option(help="The dataset's paired renders (data/interim/paired/DATASET).")],
    dataset: DatasetOption = None,
    target: TargetOption = None,
    frames: FramesOption = None,
    metrics: MetricsOption = None,
    device: DeviceOption = "cpu",
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Score the GAN of DATASET/TARGET on paired renders (the synthetic world's day test frames rendered under
    the target condition too, processed as extracted): G_A's translated day frames against the same frames'
    target renders, and G_B's way back, each beside the identity and a per-channel histogram-match baseline
    (pipeline/translation/score.py). With frames not extracted from the tree the renders come from (real data)
    or translation.source=precomputed, the score is absent and the metrics say why."""
    from pipeline.data.errors import DataError
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.translation.score import score_gan

    cfg = load(params, set_)
    key = translation_key_or_fail(cfg.translation, dataset, target)
    if frames is None:
        fail("--frames is required (the extracted frame folder of DATASET)")
    record = {"dataset": dataset, "target": target, "key": key}
    if cfg.translation.source == "precomputed":
        summary = record | {"available": False, "reason": "translation.source is 'precomputed': no generator"}
    else:
        try:
            df, _ = read_frames_or_fail(frames)
            raw_root = Path(getattr(cfg.extract, dataset).root)
            summary = record | score_gan(model, paired, frames, df, target, raw_root, device,
                                         cfg.translation.translate_batch_size)
        except (CheckpointError, DataError) as e:
            fail(str(e))
    write_metrics(metrics, summary)
    typer.echo(json.dumps(summary, indent=2, sort_keys=True))
