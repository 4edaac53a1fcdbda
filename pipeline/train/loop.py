"""The PromptMono training run (``promptmono train``): data, nets, optimiser, checkpoints, logging.

Schedule (paper §4.2): Adam, ``lr`` for ``epochs - final_epochs`` epochs, then ``lr_final``; the
scheduler steps at the *end* of an epoch, so the paper's "1e-5 at the last 5 epochs" is exactly 15 + 5
(Monodepth2's trainer steps at the start and drops one epoch early on PyTorch >= 1.1, models.md §1.5).

Determinism: nets are initialised from ``train.seed``; data order, hard views and augmentation are
functions of ``(seed, epoch, batch/sample)``; the identity-loss noise uses a generator seeded per step.
On CPU ``torch.use_deterministic_algorithms`` makes two runs bit-identical, and a run resumed from its
last checkpoint ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd
import torch
from torch.utils.data import DataLoader

from pipeline.config import Params, to_dict
from pipeline.data.manifest import read_frames
from pipeline.data.pairs import read_pairs
from pipeline.models.checkpoint import MODEL_FILE, MODEL_FORMAT, load_monodepth2_weights, load_state
from pipeline.models.depth_net import DepthNet, to_channels_last
from pipeline.models.pose import PoseNet
from pipeline.train import distributed
from pipeline.train.dataset import TrainDataset
from pipeline.train.previews import preview
from pipeline.train.sampler import batches_per_epoch, epoch_batches
from pipeline.train.samples import TrainDataError, training_table
from pipeline.train.state import (
    CHECKPOINT_FILE,
    read_checkpoint,
    rng_state,
    save_atomic,
    set_rng_state,
)
from pipeline.train.step import DIAGNOSTIC_GROUPS, training_losses
from pipeline.train.teacher import make_teacher, update_teacher
from pipeline.utils.atomic import atomic_directory, atomic_write_text
from pipeline.utils.device import resolve_device
from pipeline.utils.hashing import stable_seed, stable_token

LIVE_DIR = "dvclive"
SUMMARY_FILE = "train.json"
#: summary keys that depend on the run (wall times, where it resumed): in the stage metrics, not in train.json
RUN_KEYS = ("resumed_from", "train_seconds", "images_per_second", "seconds")


#: train.* keys that never change what a run computes (excluded from the resume fingerprint, so a run
#: killed with 2 workers may resume with 0, and from the DVC params of the train stage)
RUN_ONLY_KEYS = ("resume", "workers", "threads", "image_cache_mb")


class TrainDivergedError(TrainDataError):
    """A step whose loss or gradients are not finite (names the step, the kept checkpoint and the fix)."""


def gradient_norm(optimizer: torch.optim.Optimizer) -> float:
    """The global L2 norm of every gradient the optimizer would apply (inf or nan when any is not finite)."""
    grads = [p.grad for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
    if not grads:
        return 0.0
    return float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g.detach().float()) for g in grads])))


def run_fingerprint_sections(sections: dict[str, Any]) -> dict[str, Any]:
    """``sections`` without :data:`RUN_ONLY_KEYS` (what the resume fingerprint hashes)."""
    return sections | {"train": {k: v for k, v in sections["train"].items() if k not in RUN_ONLY_KEYS}}


def trained_sections(params: Params) -> dict[str, Any]:
    """The params a trained model depends on (recorded in checkpoints and model files)."""
    return {"model": to_dict(params.model), "pose": to_dict(params.pose), "loss": to_dict(params.loss),
            "train": to_dict(params.train), "pairs": to_dict(params.pairs)}


class GlobalPlan:
    """Every global batch of the run from step ``start`` on, lazily per epoch; this rank's share."""

    def __init__(self, n_samples, prof, seed, view_seed, probs, start, rank, world):
        self.n_per_epoch = batches_per_epoch(n_samples, prof.batch_size, prof.steps_per_epoch)
        self.total = self.n_per_epoch * prof.epochs
        self.args = (n_samples, prof.batch_size, seed, view_seed, probs, prof.steps_per_epoch)
        self.start, self.rank, self.world = start, rank, world

    def __len__(self) -> int:
        return self.total - self.start

    def __iter__(self):
        n, batch, seed, view_seed, probs, spe = self.args
        epoch = self.start // self.n_per_epoch
        first = self.start % self.n_per_epoch
        while epoch * self.n_per_epoch < self.total:
            for b in epoch_batches(n, batch, epoch, seed, view_seed, probs, spe)[first:]:
                yield b[self.rank::self.world]
            epoch, first = epoch + 1, 0


def _open_live(out: Path, resume: bool):
    from dvclive import Live  # slow import, only for the stage

    return Live(str(out / LIVE_DIR), resume=resume, dvcyaml=False, save_dvc_exp=False, report=None)


def _to_device(batch: dict, device: torch.device, channels_last: bool) -> dict:
    out = {}
    for k, v in batch.items():
        v = v.to(device, non_blocking=True)
        if channels_last and k == "hard":
            v = v.contiguous(memory_format=torch.channels_last)
        out[k] = v
    return out


def build_nets(params: Params, device: torch.device) -> tuple[DepthNet, PoseNet | None, dict]:
    torch.manual_seed(params.train.seed)
    depth = DepthNet(params.model)
    pose = PoseNet(params.pose) if params.pose.source == "learned" else None
    info: dict = {}
    if params.model.monodepth2_weights:
        info = load_monodepth2_weights(params.model.monodepth2_weights, depth, pose)
    return depth.to(device), (pose.to(device) if pose is not None else None), info


def run_training(
    params: Params,
    dataset: str,
    frames_dir: Path,
    pairs_path: Path,
    out: Path,
    checkpoint_dir: Path,
    device_name: str = "auto",
    progress: Callable[[str], None] = print,
) -> dict:
    """Train one dataset's model; writes ``out/model.pt``, ``out/train.json``, ``out/dvclive`` (all three at the
    end, atomically: during the run dvclive logs under ``checkpoint_dir/dvclive``)."""
    t_start = time.perf_counter()
    cfg, prof = params.train, params.train.selected()
    info = distributed.from_environment()
    device = resolve_device(device_name)
    if device.type == "cuda" and info.enabled:
        device = torch.device("cuda", info.local_rank)
        torch.cuda.set_device(device)
    distributed.init(info, device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    if cfg.deterministic:
        torch.use_deterministic_algorithms(True, warn_only=device.type == "cuda")
    if prof.batch_size % info.world:
        raise TrainDataError(f"train profile: batch_size {prof.batch_size} is not divisible by {info.world} processes")

    frames, frames_meta = read_frames(frames_dir / "frames.parquet")
    pairs, pairs_meta = read_pairs(pairs_path)
    table, poses, probs, hard = training_table(cfg.data, pairs, pairs_meta, frames, frames_dir)
    size = prof.size_of(dataset)
    n_batches = batches_per_epoch(len(table), prof.batch_size, prof.steps_per_epoch)
    if n_batches < 1:
        raise TrainDataError(f"{len(table)} samples < batch_size {prof.batch_size}: no full batch (lower the batch "
                             "size or set train.profiles.<p>.steps_per_epoch)")
    total_steps = n_batches * prof.epochs
    sections = trained_sections(params)
    frames_print = frames_meta.get("root_fingerprint") or frames_meta.get("raw_fingerprint")
    fingerprint = stable_token({"params": run_fingerprint_sections(sections), "dataset": dataset,
                                "frames": frames_print, "pairs": pairs_meta, "samples": table["target_id"].tolist(),
                                "world": info.world})

    depth, pose, init_info = build_nets(params, device)
    parameters = [p for net in (depth, pose) if net is not None for p in net.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(parameters, lr=prof.lr)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda e: prof.lr_at(e) / prof.lr)

    ckpt_path = checkpoint_dir / CHECKPOINT_FILE
    state = read_checkpoint(ckpt_path, fingerprint) if cfg.resume else None
    start, history = 0, []
    if state is not None:
        load_state(depth, state["depth"], f"{ckpt_path} (depth)")
        if pose is not None:
            load_state(pose, state["pose"], f"{ckpt_path} (pose)")
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        set_rng_state(state["rng"])
        start, history = int(state["step"]), list(state["history"])
        if info.is_main:
            progress(f"resuming from {ckpt_path} at step {start}/{total_steps}")
    elif info.is_main and ckpt_path.exists() and cfg.resume:
        progress(f"{ckpt_path} belongs to other params or data: starting afresh")

    amp = device.type == "cuda" and cfg.amp or device.type == "cpu" and cfg.cpu_bf16
    channels_last = device.type == "cuda" and cfg.amp
    if channels_last:
        depth = to_channels_last(depth)
    # the easy branch of L_sd: the depth net itself (the paper) or its moving average (pipeline/train/teacher.py)
    teacher = make_teacher(depth) if params.loss.sd_teacher == "ema" and params.loss.sd_weight > 0 else None
    if teacher is not None and state is not None:
        load_state(teacher, state["teacher"], f"{ckpt_path} (teacher)")
    depth_train, pose_train = depth, pose
    if info.enabled:
        from torch.nn.parallel import DistributedDataParallel as DDP

        ids = [device.index] if device.type == "cuda" else None
        depth_train = DDP(depth, device_ids=ids)
        pose_train = DDP(pose, device_ids=ids) if pose is not None else None

    view_seed = int(pairs_meta.get("seed", params.pairs.seed))
    ds = TrainDataset(table, poses, hard, size, cfg.augment, cfg.seed, cache_bytes=cfg.image_cache_mb * 2**20)
    plan = GlobalPlan(len(table), prof, cfg.seed, view_seed, probs, start, info.rank, info.world)
    loader = DataLoader(
        ds, batch_sampler=plan, num_workers=cfg.workers, pin_memory=device.type == "cuda",
        multiprocessing_context="spawn" if cfg.workers > 0 else None, persistent_workers=False,
    )

    saved = {"step": start if state is not None else 0}  # the step of the checkpoint on disk (0: none)

    def save_checkpoint(step: int) -> None:
        save_atomic({
            "fingerprint": fingerprint, "step": step, "depth": depth.state_dict(),
            "pose": pose.state_dict() if pose is not None else None, "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(), "rng": rng_state(), "history": history, "params": sections,
            "teacher": teacher.state_dict() if teacher is not None else None,
        }, ckpt_path)
        saved["step"] = step

    def diverged(at_step: int, what: str) -> TrainDivergedError:
        """The error of a step whose loss or gradients are not finite: nothing of that step was applied."""
        where = (f"the last good checkpoint, {ckpt_path} (step {saved['step']}), is kept" if saved["step"] else
                 f"no checkpoint was written yet (checkpoint_every {prof.checkpoint_every})")
        return TrainDivergedError(
            f"step {at_step}: training diverged: {what}; stopped before applying it, {where}. A rerun resumes there "
            f"and, being deterministic, diverges again: lower train.profiles.{cfg.profile}.lr (a new run) or check "
            f"the inputs of that step; `--set train.resume=false` starts over.")

    # dvclive logs into the checkpoint folder while training (it resumes there with the checkpoint) and is
    # copied into ``out`` with the model at the end: a killed run leaves no partial output folder
    live = _open_live(checkpoint_dir, resume=state is not None) if info.is_main else None
    bar = None
    if info.is_main:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, initial=start, desc=f"train {dataset}", unit="step", dynamic_ncols=True)
    window: list[dict] = []
    t_loop = time.perf_counter()
    images = 0
    autocast = torch.autocast(device.type, dtype=torch.bfloat16) if amp else nullcontext()
    depth_train.train()
    if pose_train is not None:
        pose_train.train()
    step = start
    try:
        for batch in loader:
            epoch = step // n_batches
            batch = _to_device(batch, device, channels_last)
            gen = torch.Generator(device=device).manual_seed(stable_seed(cfg.seed, "noise", step, info.rank))
            with autocast:
                outs = training_losses(batch, depth_train, pose_train, params.model, params.loss,
                                       params.pose.source, gen, easy_net=teacher if teacher is not None else depth,
                                       step=step)
            optimizer.zero_grad(set_to_none=True)
            outs.loss.backward()  # (under torchrun this all-reduces: every rank sees non-finite gradients)
            grad_norm = gradient_norm(optimizer)
            if not math.isfinite(outs.logs["total"]) or not math.isfinite(grad_norm):
                what = f"the loss is {outs.logs['total']:.4g} and the gradient norm {grad_norm:.4g}"
                raise diverged(step + 1, what)
            optimizer.step()
            if teacher is not None:
                update_teacher(teacher, depth, params.loss.sd_teacher_decay)
            step += 1
            images += batch["hard"].shape[0] * info.world
            window.append(outs.logs)
            if step % n_batches == 0:
                scheduler.step()  # end of epoch
            if info.is_main:
                bar.update(1)
                bar.set_postfix(loss=f"{outs.logs['total']:.4f}", epoch=epoch)
                if step % prof.log_every == 0 or step == total_steps:
                    mean = {k: float(np.mean([w[k] for w in window if k in w])) for k in window[-1]}
                    history.append({"step": step, "epoch": epoch, "lr": optimizer.param_groups[0]["lr"], **mean})
                    live.step = step
                    for k, v in mean.items():
                        live.log_metric(k if k.split("/")[0] in DIAGNOSTIC_GROUPS else f"loss/{k}", v)
                    live.log_metric("lr", optimizer.param_groups[0]["lr"])
                    live.next_step()
                    window = []
                if step % prof.preview_every == 0 or step == total_steps:
                    live.log_image(f"depth/{step:06d}.png", preview(batch["hard"][0], outs.disp[0]))
            if step % prof.checkpoint_every == 0 or step == total_steps:
                if info.is_main:
                    save_checkpoint(step)
                distributed.barrier(info)
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - t_loop
    summary: dict[str, Any] = {}
    if info.is_main:
        model = {
            "format": MODEL_FORMAT, "dataset": dataset, "size": list(size), "depth": depth.state_dict(),
            "pose": pose.state_dict() if pose is not None else None, "params": sections,
            "steps": step, "fingerprint": fingerprint,
        }
        first = history[0]["total"] if history else float("nan")
        last = history[-1]["total"] if history else float("nan")
        summary = {
            "dataset": dataset, "data": cfg.data, "profile": cfg.profile, "pose_source": params.pose.source,
            "prompt_module": params.model.prompt_module, "samples": len(table), "views": probs,
            "size": list(size), "steps": step, "resumed_from": start, "epochs": prof.epochs,
            "batch_size": prof.batch_size, "processes": info.world, "device": str(device), "amp_bf16": bool(amp),
            "loss_first": first, "loss_last": last, "train_seconds": round(seconds, 1),
            "images_per_second": round(images / seconds, 2) if seconds > 0 else None,
            "seconds": round(time.perf_counter() - t_start, 1), "init": init_info, "curve": history,
        }
        live.summary = {k: v for k, v in summary.items() if k in ("loss_first", "loss_last", "steps")}
        live.end()
        with atomic_directory(out) as tmp:  # model, summary and logs appear together, or not at all
            save_atomic(model, tmp / MODEL_FILE)
            # train.json is part of the cached output: only what a rerun (resumed or not) reproduces
            reproducible = {k: v for k, v in summary.items() if k not in RUN_KEYS}
            atomic_write_text(tmp / SUMMARY_FILE, json.dumps(reproducible, indent=2, sort_keys=True) + "\n")
            shutil.copytree(checkpoint_dir / LIVE_DIR, tmp / LIVE_DIR)
    distributed.barrier(info)
    distributed.shutdown(info)
    return summary


def curve_table(summary: dict) -> pd.DataFrame:
    """The loss curve of a training summary as a table (step, epoch, lr, losses)."""
    return pd.DataFrame(summary.get("curve", []))
