"""The PromptMono training run (``promptmono train``): data, nets, optimiser, checkpoints, logging.

Schedule (paper §4.2): Adam, ``lr`` for ``epochs - final_epochs`` epochs, then ``lr_final``; the
scheduler steps at the *end* of an epoch, so the paper's "1e-5 at the last 5 epochs" is exactly 15 + 5
(Monodepth2's trainer steps at the start and drops one epoch early on PyTorch >= 1.1, docs/reference/model.md §1.5).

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
from dataclasses import dataclass, field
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
from pipeline.train.threads import ThreadPolicy
from pipeline.utils.atomic import atomic_directory, atomic_write_text
from pipeline.utils.device import resolve_device
from pipeline.utils.hashing import sha256_file, stable_seed, stable_token

LIVE_DIR = "dvclive"
SUMMARY_FILE = "train.json"
#: summary keys that depend on the run (wall times, where it resumed): in the stage metrics, not in train.json
RUN_KEYS = ("resumed_from", "train_seconds", "images_per_second", "seconds", "threads")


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


@dataclass
class TrainingData:
    """The run's samples and what is derived from them alone."""

    table: pd.DataFrame
    poses: Any
    probs: dict
    hard: Any
    size: tuple[int, int]
    n_batches: int  # batches per epoch
    total_steps: int
    view_seed: int
    fingerprint: str  # what a checkpoint must match to be resumed


@dataclass
class Nets:
    """What the run optimises, and the wrappers it trains through (DDP under torchrun)."""

    depth: DepthNet
    pose: PoseNet | None
    teacher: DepthNet | None  # the EMA teacher of L_sd (None: the depth net teaches itself)
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    init_info: dict
    depth_train: torch.nn.Module
    pose_train: torch.nn.Module | None


@dataclass
class Progress:
    """Where the run is: the next step, the loss history and the step of the checkpoint on disk."""

    start: int
    history: list
    saved_step: int
    resumed: bool
    threads: dict = field(default_factory=dict)  # {step: intra-op threads from that step on} (train.threads)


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
    info, device = _set_up_processes(params, device_name)
    data = _load_training_data(params, dataset, frames_dir, pairs_path, info)
    depth, pose, init_info = build_nets(params, device)
    optimizer, scheduler = _build_optimiser(params, depth, pose)
    ckpt_path = checkpoint_dir / CHECKPOINT_FILE
    state, run = _resume(params, data, ckpt_path, depth, pose, optimizer, scheduler, info, progress)
    nets = _prepare_nets(params, device, info, depth, pose, optimizer, scheduler, init_info, state, ckpt_path)
    loader = _make_loader(params, data, run.start, info, device)
    live = _open_live(checkpoint_dir, resume=run.resumed) if info.is_main else None
    step, images, seconds = _train(params, dataset, data, nets, run, loader, live, ckpt_path, info, device)
    summary: dict[str, Any] = {}
    if info.is_main:
        summary = _summary(params, dataset, data, nets, run, step, images, seconds, info, device)
        summary["seconds"] = round(time.perf_counter() - t_start, 1)
        _write_outputs(out, checkpoint_dir, live, params, dataset, data, nets, step, summary)
    distributed.barrier(info)
    distributed.shutdown(info)
    return summary


def _set_up_processes(params: Params, device_name: str) -> tuple[distributed.DistInfo, torch.device]:
    """The device, the process group under torchrun, threads and determinism."""
    cfg, prof = params.train, params.train.selected()
    info = distributed.from_environment()
    device = resolve_device(device_name)
    if device.type == "cuda" and info.enabled:
        device = torch.device("cuda", info.local_rank)
        torch.cuda.set_device(device)
    distributed.init(info, device)
    if isinstance(cfg.threads, int):
        torch.set_num_threads(cfg.threads)  # (auto: chosen when the steps start, pipeline/train/threads.py)
    if cfg.deterministic:
        torch.use_deterministic_algorithms(True, warn_only=device.type == "cuda")
    if prof.batch_size % info.world:
        raise TrainDataError(f"train profile: batch_size {prof.batch_size} is not divisible by {info.world} processes")
    return info, device


def _load_training_data(params: Params, dataset: str, frames_dir: Path, pairs_path: Path,
                        info: distributed.DistInfo) -> TrainingData:
    """The training samples of ``cfg.data``, the schedule's length and the resume fingerprint."""
    cfg, prof = params.train, params.train.selected()
    frames, frames_meta = read_frames(frames_dir / "frames.parquet")
    pairs, pairs_meta = read_pairs(pairs_path)
    table, poses, probs, hard = training_table(cfg.data, pairs, pairs_meta, frames, frames_dir)
    n_batches = batches_per_epoch(len(table), prof.batch_size, prof.steps_per_epoch)
    if n_batches < 1:
        raise TrainDataError(f"{len(table)} samples < batch_size {prof.batch_size}: no full batch (lower the batch "
                             "size or set train.profiles.<p>.steps_per_epoch)")
    frames_print = frames_meta.get("root_fingerprint") or frames_meta.get("raw_fingerprint")
    fingerprint = stable_token({"params": run_fingerprint_sections(trained_sections(params)), "dataset": dataset,
                                "frames": frames_print, "pairs": pairs_meta, "samples": table["target_id"].tolist(),
                                "world": info.world} | _starting_weights(params))
    return TrainingData(table, poses, probs, hard, prof.size_of(dataset), n_batches, n_batches * prof.epochs,
                        int(pairs_meta.get("seed", params.pairs.seed)), fingerprint)


def _starting_weights(params: Params) -> dict:
    """The content of the weights file the depth encoder starts from (``model.pretrained``), for the fingerprint:
    a checkpoint is resumed only by a run that started from the same weights, also when a pretrained encoder
    was rewritten in place (same path). Empty without one, so scratch runs keep their fingerprint."""
    path = params.model.pretrained
    return {"pretrained_sha256": sha256_file(path)} if path and Path(path).is_file() else {}


def _build_optimiser(params: Params, depth: DepthNet, pose: PoseNet | None):
    """Adam over every trainable weight, and the per-epoch learning-rate schedule."""
    prof = params.train.selected()
    parameters = [p for net in (depth, pose) if net is not None for p in net.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(parameters, lr=prof.lr)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda e: prof.lr_at(e) / prof.lr)
    return optimizer, scheduler


def _resume(params, data: TrainingData, ckpt_path: Path, depth, pose, optimizer, scheduler,
            info: distributed.DistInfo, progress: Callable[[str], None]) -> tuple[dict | None, Progress]:
    """Load the checkpoint of this very run (same fingerprint) into the nets, optimiser, schedule and RNGs."""
    resume = params.train.resume
    state = read_checkpoint(ckpt_path, data.fingerprint) if resume else None
    if state is None:
        if info.is_main and ckpt_path.exists() and resume:
            progress(f"{ckpt_path} belongs to other params or data: starting afresh")
        return None, Progress(start=0, history=[], saved_step=0, resumed=False)
    load_state(depth, state["depth"], f"{ckpt_path} (depth)")
    if pose is not None:
        load_state(pose, state["pose"], f"{ckpt_path} (pose)")
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    set_rng_state(state["rng"])
    start = int(state["step"])
    if info.is_main:
        progress(f"resuming from {ckpt_path} at step {start}/{data.total_steps}")
    return state, Progress(start=start, history=list(state["history"]), saved_step=start, resumed=True)


def _prepare_nets(params, device, info, depth, pose, optimizer, scheduler, init_info, state, ckpt_path) -> Nets:
    """Memory layout, the L_sd teacher (restored on resume) and the DDP wrappers under torchrun."""
    if _channels_last(params, device):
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
    return Nets(depth, pose, teacher, optimizer, scheduler, init_info, depth_train, pose_train)


def _amp(params: Params, device: torch.device) -> bool:
    cfg = params.train
    return device.type == "cuda" and cfg.amp or device.type == "cpu" and cfg.cpu_bf16


def _channels_last(params: Params, device: torch.device) -> bool:
    """channels_last with bf16 autocast (CUDA ``amp``, CPU ``cpu_bf16``): faster there; in float32 on CPU it
    changes gradients by ~1e-3 relative for ~1.1x (bench/train_step_ab.py), so float32 runs keep NCHW."""
    return _amp(params, device)


def _make_loader(params: Params, data: TrainingData, start: int, info, device: torch.device) -> DataLoader:
    """This rank's batches from step ``start`` on (deterministic order, hard views drawn per batch)."""
    cfg, prof = params.train, params.train.selected()
    ds = TrainDataset(data.table, data.poses, data.hard, data.size, cfg.augment, cfg.seed,
                      cache_bytes=cfg.image_cache_mb * 2**20)
    plan = GlobalPlan(len(data.table), prof, cfg.seed, data.view_seed, data.probs, start, info.rank, info.world)
    return DataLoader(
        ds, batch_sampler=plan, num_workers=cfg.workers, pin_memory=device.type == "cuda",
        multiprocessing_context="spawn" if cfg.workers > 0 else None, persistent_workers=False,
    )


def _save_checkpoint(path: Path, params: Params, data: TrainingData, nets: Nets, run: Progress, step: int) -> None:
    save_atomic({
        "fingerprint": data.fingerprint, "step": step, "depth": nets.depth.state_dict(),
        "pose": nets.pose.state_dict() if nets.pose is not None else None, "optimizer": nets.optimizer.state_dict(),
        "scheduler": nets.scheduler.state_dict(), "rng": rng_state(), "history": run.history,
        "params": trained_sections(params),
        "teacher": nets.teacher.state_dict() if nets.teacher is not None else None,
    }, path)
    run.saved_step = step


def _diverged(params: Params, ckpt_path: Path, run: Progress, at_step: int, what: str) -> TrainDivergedError:
    """The error of a step whose loss or gradients are not finite: nothing of that step was applied."""
    cfg, prof = params.train, params.train.selected()
    where = (f"the last good checkpoint, {ckpt_path} (step {run.saved_step}), is kept" if run.saved_step else
             f"no checkpoint was written yet (checkpoint_every {prof.checkpoint_every})")
    return TrainDivergedError(
        f"step {at_step}: training diverged: {what}; stopped before applying it, {where}. A rerun resumes there "
        f"and, being deterministic, diverges again: lower train.profiles.{cfg.profile}.lr (a new run) or check "
        f"the inputs of that step; `--set train.resume=false` starts over.")


def _train(params, dataset, data: TrainingData, nets: Nets, run: Progress, loader, live, ckpt_path, info,
           device) -> tuple[int, int, float]:
    """Every remaining step; returns (steps done, images seen, seconds of the loop)."""
    prof = params.train.selected()
    bar = None
    if info.is_main:
        from tqdm import tqdm

        bar = tqdm(total=data.total_steps, initial=run.start, desc=f"train {dataset}", unit="step",
                   dynamic_ncols=True)
    window: list[dict] = []
    t_loop = time.perf_counter()
    images = 0
    autocast = torch.autocast(device.type, dtype=torch.bfloat16) if _amp(params, device) else nullcontext()
    nets.depth_train.train()
    if nets.pose_train is not None:
        nets.pose_train.train()
    step = run.start
    threads = ThreadPolicy(params.train.threads)
    threads.start(step)
    try:
        for batch in loader:
            threads.step(step)
            batch = _to_device(batch, device, _channels_last(params, device))
            outs = _apply_step(params, nets, batch, step, info, device, autocast, ckpt_path, run,
                               diagnose=info.is_main and _logged(prof, data, step + 1))
            epoch, step = step // data.n_batches, step + 1
            images += batch["hard"].shape[0] * info.world
            window.append(outs.logs)
            if step % data.n_batches == 0:
                nets.scheduler.step()  # end of epoch
            if info.is_main:
                bar.update(1)
                bar.set_postfix(loss=f"{outs.logs['total']:.4f}", epoch=epoch)
                window = _log(live, prof, data, nets, run, step, epoch, window, batch, outs)
            if step % prof.checkpoint_every == 0 or step == data.total_steps:
                if info.is_main:
                    _save_checkpoint(ckpt_path, params, data, nets, run, step)
                distributed.barrier(info)
    finally:
        if bar is not None:
            bar.close()
    run.threads = {str(at): n for at, n in threads.history}
    return step, images, time.perf_counter() - t_loop


def _apply_step(params: Params, nets: Nets, batch: dict, step: int, info, device, autocast, ckpt_path: Path,
                run: Progress, diagnose: bool = False):
    """One optimisation step: losses (under ``autocast``), backward, a finiteness check, Adam, the teacher.
    ``diagnose``: the step is logged, so its logs also get the diagnostics that cost a little (prompt figures)."""
    cfg = params.train
    gen = torch.Generator(device=device).manual_seed(stable_seed(cfg.seed, "noise", step, info.rank))
    with autocast:
        outs = training_losses(batch, nets.depth_train, nets.pose_train, params.model, params.loss,
                               params.pose.source, gen,
                               easy_net=nets.teacher if nets.teacher is not None else nets.depth, step=step,
                               diagnose=diagnose)
    nets.optimizer.zero_grad(set_to_none=True)
    outs.loss.backward()  # (under torchrun this all-reduces: every rank sees non-finite gradients)
    grad_norm = gradient_norm(nets.optimizer)
    if not math.isfinite(outs.logs["total"]) or not math.isfinite(grad_norm):
        what = f"the loss is {outs.logs['total']:.4g} and the gradient norm {grad_norm:.4g}"
        raise _diverged(params, ckpt_path, run, step + 1, what)
    nets.optimizer.step()
    if nets.teacher is not None:
        update_teacher(nets.teacher, nets.depth, params.loss.sd_teacher_decay)
    return outs


def _log(live, prof, data: TrainingData, nets: Nets, run: Progress, step: int, epoch: int, window: list[dict],
         batch: dict, outs) -> list[dict]:
    """dvclive metrics (means over the window since the last log; a key only some steps log, e.g. the prompt
    figures of the logged step, is the mean over those) and depth previews; returns the new window."""
    if _logged(prof, data, step):
        mean = {k: float(np.mean([w[k] for w in window if k in w])) for k in window[-1]}
        lr = nets.optimizer.param_groups[0]["lr"]
        run.history.append({"step": step, "epoch": epoch, "lr": lr, **mean})
        live.step = step
        for k, v in mean.items():
            live.log_metric(k if k.split("/")[0] in DIAGNOSTIC_GROUPS else f"loss/{k}", v)
        live.log_metric("lr", lr)
        live.next_step()
        window = []
    if step % prof.preview_every == 0 or step == data.total_steps:
        live.log_image(f"depth/{step:06d}.png", preview(batch["hard"][0], outs.disp[0]))
    return window


def _logged(prof, data: TrainingData, step: int) -> bool:
    """Whether dvclive logs when ``step`` steps are done: every ``log_every`` and at the last step."""
    return step % prof.log_every == 0 or step == data.total_steps


def _summary(params, dataset, data: TrainingData, nets: Nets, run: Progress, step: int, images: int,
             seconds: float, info, device) -> dict[str, Any]:
    cfg, prof = params.train, params.train.selected()
    history = run.history
    return {
        "dataset": dataset, "data": cfg.data, "profile": cfg.profile, "pose_source": params.pose.source,
        "prompt_module": params.model.prompt_module, "samples": len(data.table), "views": data.probs,
        "size": list(data.size), "steps": step, "resumed_from": run.start, "epochs": prof.epochs,
        "batch_size": prof.batch_size, "processes": info.world, "device": str(device),
        "amp_bf16": bool(_amp(params, device)), "threads": run.threads,
        "loss_first": history[0]["total"] if history else float("nan"),
        "loss_last": history[-1]["total"] if history else float("nan"),
        "train_seconds": round(seconds, 1),
        "images_per_second": round(images / seconds, 2) if seconds > 0 else None,
        "init": nets.init_info, "curve": history,
    }


def _write_outputs(out: Path, checkpoint_dir: Path, live, params, dataset, data: TrainingData, nets: Nets,
                   step: int, summary: dict) -> None:
    """The model file, train.json and the dvclive logs, together and atomically."""
    model = {
        "format": MODEL_FORMAT, "dataset": dataset, "size": list(data.size), "depth": nets.depth.state_dict(),
        "pose": nets.pose.state_dict() if nets.pose is not None else None, "params": trained_sections(params),
        "steps": step, "fingerprint": data.fingerprint,
    }
    live.summary = {k: v for k, v in summary.items() if k in ("loss_first", "loss_last", "steps")}
    live.end()
    with atomic_directory(out) as tmp:  # model, summary and logs appear together, or not at all
        save_atomic(model, tmp / MODEL_FILE)
        # train.json is part of the cached output: only what a rerun (resumed or not) reproduces
        reproducible = {k: v for k, v in summary.items() if k not in RUN_KEYS}
        atomic_write_text(tmp / SUMMARY_FILE, json.dumps(reproducible, indent=2, sort_keys=True) + "\n")
        shutil.copytree(checkpoint_dir / LIVE_DIR, tmp / LIVE_DIR)


def curve_table(summary: dict) -> pd.DataFrame:
    """The loss curve of a training summary as a table (step, epoch, lr, losses)."""
    return pd.DataFrame(summary.get("curve", []))
