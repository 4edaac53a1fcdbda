"""`promptmono train`: PromptMono's siamese self-distillation training (paper §3.2, §4.2)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import (
    AutoDeviceOption,
    MetricsOption,
    ParamsOption,
    SetOption,
    fail,
    load,
    stage_defaults_or_fail,
    write_metrics,
)


def train(
    dataset: Annotated[str, typer.Option(help="robotcar | nuscenes (selects train.profiles.<p>.size).")],
    frames: Annotated[
        Optional[Path], typer.Option(help="Frame folder of `promptmono extract` (frames.parquet + images/).")
    ] = None,
    pairs: Annotated[
        Optional[Path], typer.Option(help="Pair manifest of `promptmono pairs` (data/pairs/DATASET.parquet).")
    ] = None,
    out: Annotated[
        Optional[Path], typer.Option(help="Output folder: model.pt (final weights), train.json, dvclive/.")
    ] = None,
    checkpoints: Annotated[
        Optional[Path], typer.Option(help="Folder of the resumable checkpoint last.pt (kept between runs; "
                                          "train.resume).")
    ] = None,
    init: Annotated[
        Optional[Path], typer.Option(help="Folder of `promptmono pretrain` (models/pretrained/DATASET): the encoder "
                                          "the run starts from with model.init: pretrained.")
    ] = None,
    metrics: MetricsOption = None,
    device: AutoDeviceOption = "auto",
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Train the depth network (ResNet encoder + decoder with one GCPA module at the deepest level,
    `model.*`) and, with `pose.source: learned`, the Monodepth2 pose network, for one dataset.

    Each minibatch holds hard views drawn uniformly over the conditions of the pair manifest; the
    photometric loss warps the easy (day) sources with the hard-view depth (Eq. 7-8), L_sd distils the
    easy branch's inverse depth into the hard branch (Eq. 9), plus edge-aware smoothness and, with
    `loss.velocity_weight > 0`, weak velocity supervision. `train.profile` picks the budget
    (paper | bench | demo). Checkpoints are written every `checkpoint_every` steps; with `train.resume`
    a killed run continues exactly where it stopped. Multi-GPU / multi-process: launch with
    `torchrun --nproc_per_node N -m stages train ...` (gloo on CPU, NCCL on CUDA).

    In the repository root, the path options left out (--frames, --pairs, --out, --checkpoints, --init) are
    those dvc.yaml's stage train@DATASET passes: `promptmono train --dataset robotcar` runs that stage's
    command (--metrics only when given)."""
    from pipeline.config import ConfigError
    from pipeline.data.errors import DataError
    from pipeline.data.manifest import ManifestError
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.train.loop import run_training
    from pipeline.train.pretrain import row_params
    from pipeline.utils.device import DeviceError

    paths = stage_defaults_or_fail("train", dataset, {"--frames": frames, "--pairs": pairs, "--out": out,
                                                      "--checkpoints": checkpoints, "--init": init},
                                   required=("--frames", "--pairs", "--out", "--checkpoints"))
    frames, pairs, out, checkpoints, init = paths.values()
    p = load(params, set_)
    try:
        p = row_params(p, dataset, init, frames)
        summary = run_training(p, dataset, frames, pairs, out, checkpoints, device, progress=typer.echo)
    except (ConfigError, DataError, ManifestError, CheckpointError, DeviceError) as e:
        fail(str(e))
    if not summary:  # a non-zero rank of a torchrun job
        return
    figures = {k: v for k, v in summary.items() if k != "curve"}
    write_metrics(metrics, figures)
    typer.echo(json.dumps({k: figures[k] for k in ("steps", "loss_first", "loss_last", "train_seconds",
                                                   "images_per_second")}, sort_keys=True))


