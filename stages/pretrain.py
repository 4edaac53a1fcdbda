"""`promptmono pretrain`: the shared in-domain encoder a training row starts from with `model.init: pretrained`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from stages.common import AutoDeviceOption, MetricsOption, ParamsOption, SetOption, fail, load, write_metrics


def pretrain(
    dataset: Annotated[str, typer.Option(help="robotcar | nuscenes (selects train.profiles.<p>.size).")],
    frames: Annotated[Path, typer.Option(help="Frame folder of `promptmono extract` (frames.parquet + images/).")],
    out: Annotated[Path, typer.Option(help="Output folder: resnet.pth (the encoder) and pretrain.json.")],
    checkpoints: Annotated[
        Path, typer.Option(help="Folder of the resumable checkpoint last.pt and the run's own output (train.resume).")
    ],
    metrics: MetricsOption = None,
    device: AutoDeviceOption = "auto",
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Pretrain one dataset's depth encoder, the stand-in for ImageNet weights that every training row of
    the dataset can start from (`model.init: pretrained`; its decoder starts fresh).

    The run is Monodepth2: the baseline decoder (no GCPA), no L_sd, the day-clear samples alone, the rows'
    pose source (`pose.source`), losses and image size, for `pretrain.steps_factor` times a row's budget
    (`train.profiles.<train.profile>`), seeded by `pretrain.seed`. It writes `resnet.pth` in torchvision's
    ResNet layout (what `model.pretrained` loads) and `pretrain.json`. With `model.init: scratch` (the
    default) it writes only the record that no encoder is pretrained. Resumable like `promptmono train`."""
    from pipeline.train.pretrain import run_pretrain

    p = load(params, set_)
    try:
        summary = run_pretrain(p, dataset, frames, out, checkpoints, device, progress=typer.echo)
    except Exception as e:
        if not isinstance(e, _reported_errors()):
            raise
        fail(str(e))
    if not summary:  # a non-zero rank of a torchrun job
        return
    figures = {k: v for k, v in summary.items() if k != "curve"}
    write_metrics(metrics, figures)
    shown = ("init", "steps", "loss_first", "loss_last", "train_seconds")
    typer.echo(json.dumps({k: figures[k] for k in shown if k in figures}, sort_keys=True))


def _reported_errors() -> tuple[type[Exception], ...]:
    """The errors reported in one line (imported only when one is raised: with model.init: scratch the stage
    does not import torch)."""
    from pipeline.config import ConfigError
    from pipeline.data.errors import DataError
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.utils.device import DeviceError

    return ConfigError, DataError, CheckpointError, DeviceError
