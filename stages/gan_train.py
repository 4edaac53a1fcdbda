"""`promptmono gan train`: one CycleGAN day-clear -> night / rain (paper §3.2.1, Eq. 4).

Kept apart from `gan_translate.py` so that DVC retrains a GAN only when its own code changes.
"""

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


def train(
    out: Annotated[Path, typer.Option(help="Output folder: latest_net_{G_A,G_B,D_A,D_B}.pth, train.json, dvclive/.")],
    frames: FramesOption = None,
    dataset: DatasetOption = None,
    target: TargetOption = None,
    metrics: MetricsOption = None,
    resume: Annotated[
        bool, typer.Option(help="Continue from the work folder's train_state.pt (.OUT.resume/, written every epoch).")
    ] = False,
    device: DeviceOption = "cpu",
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Train an unpaired CycleGAN between the day-clear train images and the target condition's train
    images of one dataset (translation.profile selects the configuration; faithful = the original
    CycleGAN). Logs losses, held-out distances and a per-epoch sample grid (day | translated | cycled)
    with dvclive; checkpoints use the original key names. With translation.source=precomputed it only
    records that the translation comes from translation.precomputed_dir; with translation.reuse.<key> set it
    copies that trained GAN instead of training (a crop change then keeps the GAN)."""
    from pipeline.config import ConfigError, to_dict
    from pipeline.data.errors import DataError
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.translation.domains import domains
    from pipeline.translation.images import ImageError
    from pipeline.translation.train import TRAIN_FILE, run_train
    from pipeline.utils.atomic import atomic_directory, atomic_write_text

    cfg = load(params, set_).translation
    key = translation_key_or_fail(cfg, dataset, target)
    meta = {"dataset": dataset, "target": target, "key": key, "profile_name": cfg.profile, "seed": cfg.seed}
    if cfg.source == "precomputed":
        with atomic_directory(out) as tmp:
            rec = meta | {"source": "precomputed", "precomputed_dir": cfg.precomputed_dir}
            atomic_write_text(tmp / TRAIN_FILE, json.dumps(rec, indent=2, sort_keys=True) + "\n")
        write_metrics(metrics, rec)
        typer.echo(f"translation.source=precomputed: no training; images come from {cfg.precomputed_dir}")
        return
    if cfg.reuse.get(key):
        from pipeline.translation.reuse import ReuseError, reuse_trained

        try:
            rec = reuse_trained(cfg.reuse[key], out, meta)
        except (ReuseError, CheckpointError) as e:
            fail(str(e))
        write_metrics(metrics, rec)
        typer.echo(f"translation.reuse: {key} copied from {cfg.reuse[key]} (no training)")
        return
    if frames is None:
        fail("--frames is required to train")
    try:
        prof = cfg.selected()
        df, frames_meta = read_frames_or_fail(frames)
        dom = domains(df, frames, target)
        meta |= {"source": "train", "frames_fingerprint": frames_meta.get("root_fingerprint")}
        typer.echo(
            f"{key}: {len(dom.a_train)} day-clear vs {len(dom.b_train)} {target} train images, profile "
            f"{cfg.profile}: {json.dumps(to_dict(prof), sort_keys=True)}"
        )
        summary = run_train(
            prof, dom, out, seed=cfg.seed, target=target, meta=meta, resume=resume, device=device, progress=typer.echo
        )
    except (ConfigError, DataError, ImageError, CheckpointError) as e:
        fail(str(e))
    write_metrics(metrics, summary)
    typer.echo(
        json.dumps({k: summary[k] for k in ("seconds", "train_images_per_second", "heldout") if k in summary}, indent=2)
    )
