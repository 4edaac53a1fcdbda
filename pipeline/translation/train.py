"""Unpaired CycleGAN training between a dataset's day-clear images and one target condition.

The objective and update order are the original's (``models/cycle_gan_model.py``, docs/reference/model.md §4):

* ``G_A``: day -> target, judged by ``D_A``; ``G_B``: target -> day, judged by ``D_B``.
* Generator step (discriminators frozen): ``L_G = GAN(D_A(G_A(a)), 1) + GAN(D_B(G_B(b)), 1)
  + lambda_cycle (|G_B(G_A(a)) - a|_1 + |G_A(G_B(b)) - b|_1)
  + lambda_cycle lambda_identity (|G_A(b) - b|_1 + |G_B(a) - a|_1)``.
* Discriminator step on image-pool fakes: ``L_D_A = 0.5 (GAN(D_A(b), 1) + GAN(D_A(pool_B(G_A(a))), 0))``
  and likewise ``L_D_B``. ``GAN`` is MSE against the label (LSGAN) or BCE-with-logits (vanilla).
* Adam(lr, (beta1, beta2)) for both generators together and both discriminators together; the
  ``linear`` policy of :mod:`.schedule`; ``normal`` init with gain 0.02.
* Data: the original's epoch is ``max(|A|, |B|)`` images, A in a shuffled order and B drawn at random;
  each image is preprocessed (``resize_and_crop`` to ``load_size`` then a random ``crop_size`` crop,
  ``scale_width_and_crop`` or ``crop``) and flipped at random. ``iterations_per_epoch`` shortens
  epochs (the demo profile); batches always hold ``batch_size`` images (the index stream wraps).

Reproducibility: torch is seeded once before the networks are built; every epoch's data order, crops,
flips and image-pool draws come from ``numpy.random.default_rng([seed, epoch, stream])``, so a run
restarted from ``train_state.pt`` (written atomically after every epoch) continues exactly.

Outputs in ``out``: ``latest_net_{G_A,G_B,D_A,D_B}.pth`` (bare state dicts with the original key names,
so ours and official checkpoints interchange), ``train.json`` (what was trained, deterministic),
``dvclive/`` (per-epoch losses, LR, held-out distances; ``plots/images/samples/<epoch>.png`` grids of
held-out day | translated | cycled). ``train_state.pt`` is removed once training finishes.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import torch
from torch import nn

from pipeline.config import GanProfile, to_dict
from pipeline.data.images import read_rgb
from pipeline.models.checkpoint import load_checkpoint
from pipeline.models.cyclegan import NLayerDiscriminator, ResnetGenerator, count_parameters, init_weights
from pipeline.translation.domains import Domains
from pipeline.translation.images import to_tensor, to_uint8
from pipeline.translation.pool import ImagePool
from pipeline.translation.schedule import lr_factor
from pipeline.translation.stats import SetStats, distances
from pipeline.utils.atomic import atomic_write_bytes, atomic_write_text, replace_folder

STATE_FILE = "train_state.pt"
TRAIN_FILE = "train.json"
LIVE_DIR = "dvclive"
NET_NAMES = ("G_A", "G_B", "D_A", "D_B")
#: RNG streams derived from (seed, epoch)
STREAM_ORDER, STREAM_AUGMENT, STREAM_POOL_A, STREAM_POOL_B = range(4)
#: decoded images are kept in memory when a whole domain fits (real datasets are read on demand)
CACHE_LIMIT_BYTES = 1 << 30
#: the held-out distance is logged at this many evenly spaced epochs, on at most EVAL_SUBSET images
#: (the final figure in the summary uses every held-out image)
EVAL_POINTS = 4
EVAL_SUBSET = 6
#: sample grids are written at most this wide per panel (pixels), to keep the PNGs small
GRID_PANEL_MAX_WIDTH = 288
FLIP_PROBABILITY = 0.5


def checkpoint_name(net: str) -> str:
    """The original's file name of the latest checkpoint of ``net`` (``latest_net_G_A.pth`` ...)."""
    return f"latest_net_{net}.pth"


# --------------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------------


class ImageSource:
    """Decoded RGB images of one domain, cached in memory when they fit in ``CACHE_LIMIT_BYTES``."""

    def __init__(self, paths: list[Path]) -> None:
        self.paths = list(paths)
        first = read_rgb(self.paths[0])
        self.cache: dict[int, np.ndarray] | None = {} if first.nbytes * len(self.paths) <= CACHE_LIMIT_BYTES else None

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> np.ndarray:
        if self.cache is None:
            return read_rgb(self.paths[i])
        if i not in self.cache:
            self.cache[i] = read_rgb(self.paths[i])
        return self.cache[i]


def preprocess(image: np.ndarray, prof: GanProfile, rng: np.random.Generator) -> np.ndarray:
    """One training view of ``image`` (H, W, 3 uint8) -> (crop, crop, 3) uint8 (``base_dataset.get_transform``)."""
    h, w = image.shape[:2]
    if prof.preprocess == "resize_and_crop":
        image = cv2.resize(image, (prof.load_size, prof.load_size), interpolation=cv2.INTER_CUBIC)
    elif prof.preprocess == "scale_width_and_crop":
        nh = max(int(round(prof.load_size * h / w)), prof.crop_size)
        if (w, h) != (prof.load_size, nh):
            image = cv2.resize(image, (prof.load_size, nh), interpolation=cv2.INTER_CUBIC)
    h, w = image.shape[:2]
    c = prof.crop_size
    if h < c or w < c:
        raise ValueError(f"translation profile: crop_size {c} exceeds the {w}x{h} training image")
    y, x = int(rng.integers(h - c + 1)), int(rng.integers(w - c + 1))
    crop = image[y : y + c, x : x + c]
    if prof.flip and rng.random() < FLIP_PROBABILITY:
        crop = crop[:, ::-1]
    return np.ascontiguousarray(crop)


def epoch_indices(rng: np.random.Generator, n_a: int, n_b: int, batch: int, iterations: int | None) -> tuple:
    """``(a_idx, b_idx)``, each (iterations, batch): A walks a shuffled order of ``max(n_a, n_b)``
    indices (mod ``n_a``), B is drawn uniformly (``unaligned_dataset``, ``serial_batches`` off)."""
    n = max(n_a, n_b)
    iterations = iterations or math.ceil(n / batch)
    total = iterations * batch
    order = np.concatenate([rng.permutation(n) for _ in range(math.ceil(total / n))])[:total]
    return (order % n_a).reshape(iterations, batch), rng.integers(n_b, size=(iterations, batch))


# --------------------------------------------------------------------------------------------------
# Model
# --------------------------------------------------------------------------------------------------


class GanLoss(nn.Module):
    """LSGAN (MSE to 1/0) or vanilla (BCE with logits) against a constant real/fake label map."""

    def __init__(self, mode: str) -> None:
        super().__init__()
        self.loss = nn.MSELoss() if mode == "lsgan" else nn.BCEWithLogitsLoss()

    def forward(self, prediction: torch.Tensor, real: bool) -> torch.Tensor:
        return self.loss(prediction, torch.full_like(prediction, 1.0 if real else 0.0))


@dataclass
class CycleGan:
    """The four networks, their two optimisers and the two image pools."""

    prof: GanProfile
    device: torch.device
    nets: dict[str, nn.Module] = field(default_factory=dict)

    def __post_init__(self) -> None:
        p = self.prof
        for name in NET_NAMES:
            net = ResnetGenerator(p.ngf, p.n_blocks) if name[0] == "G" else NLayerDiscriminator(p.ndf, p.n_layers_d)
            self.nets[name] = init_weights(net, p.init_gain).to(self.device)
        betas = (p.beta1, p.beta2)
        gens = itertools.chain(self.nets["G_A"].parameters(), self.nets["G_B"].parameters())
        discs = itertools.chain(self.nets["D_A"].parameters(), self.nets["D_B"].parameters())
        self.opt_g = torch.optim.Adam(gens, lr=p.lr, betas=betas)
        self.opt_d = torch.optim.Adam(discs, lr=p.lr, betas=betas)
        self.pool_a, self.pool_b = ImagePool(p.pool_size), ImagePool(p.pool_size)  # fakes of A / of B
        self.gan = GanLoss(p.gan_mode)
        self.l1 = nn.L1Loss()

    def set_lr(self, lr: float) -> None:
        for opt in (self.opt_g, self.opt_d):
            for group in opt.param_groups:
                group["lr"] = lr

    def step(self, real_a: torch.Tensor, real_b: torch.Tensor) -> dict[str, float]:
        """One generator update then one discriminator update; returns the loss terms."""
        n, p = self.nets, self.prof
        lam, lam_idt = p.lambda_cycle, p.lambda_cycle * p.lambda_identity
        fake_b = n["G_A"](real_a)  # (B, 3, c, c)
        rec_a = n["G_B"](fake_b)
        fake_a = n["G_B"](real_b)
        rec_b = n["G_A"](fake_a)
        for d in (n["D_A"], n["D_B"]):
            d.requires_grad_(False)
        losses = {}
        if lam_idt > 0:
            losses["idt_A"] = self.l1(n["G_A"](real_b), real_b) * lam_idt
            losses["idt_B"] = self.l1(n["G_B"](real_a), real_a) * lam_idt
        losses["G_A"] = self.gan(n["D_A"](fake_b), True)
        losses["G_B"] = self.gan(n["D_B"](fake_a), True)
        losses["cycle_A"] = self.l1(rec_a, real_a) * lam
        losses["cycle_B"] = self.l1(rec_b, real_b) * lam
        loss_g = sum(losses.values())
        self.opt_g.zero_grad(set_to_none=True)
        loss_g.backward()
        self.opt_g.step()
        for d in (n["D_A"], n["D_B"]):
            d.requires_grad_(True)
        pooled_b, pooled_a = self.pool_b.query(fake_b), self.pool_a.query(fake_a)
        losses["D_A"] = 0.5 * (self.gan(n["D_A"](real_b), True) + self.gan(n["D_A"](pooled_b), False))
        losses["D_B"] = 0.5 * (self.gan(n["D_B"](real_a), True) + self.gan(n["D_B"](pooled_a), False))
        self.opt_d.zero_grad(set_to_none=True)
        (losses["D_A"] + losses["D_B"]).backward()
        self.opt_d.step()
        return {k: float(v.detach()) for k, v in losses.items()} | {"G": float(loss_g.detach())}

    def state(self, epoch: int) -> dict:
        return {
            "epoch": epoch,
            **{name: net.state_dict() for name, net in self.nets.items()},
            "opt_G": self.opt_g.state_dict(),
            "opt_D": self.opt_d.state_dict(),
            "pool_A": self.pool_a.state(),
            "pool_B": self.pool_b.state(),
        }

    def load(self, state: dict) -> int:
        for name, net in self.nets.items():
            net.load_state_dict(state[name], strict=True)
        self.opt_g.load_state_dict(state["opt_G"])
        self.opt_d.load_state_dict(state["opt_D"])
        # the state is read on the CPU (load_checkpoint); the pools feed the discriminators on self.device
        self.pool_a.load([t.to(self.device) for t in state["pool_A"]])
        self.pool_b.load([t.to(self.device) for t in state["pool_B"]])
        return int(state["epoch"])


def _save(obj, path: Path) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------------------------------
# Held-out check and sample grid
# --------------------------------------------------------------------------------------------------


@torch.no_grad()
def translate_arrays(net: nn.Module, images: list[np.ndarray], device: torch.device) -> list[np.ndarray]:
    """Translate same-size RGB uint8 images one at a time (sizes are multiples of 4 here)."""
    was_training = net.training
    net.eval()
    out = [to_uint8(net(to_tensor(im).to(device)))[0] for im in images]
    net.train(was_training)
    return out


def _panel(image: np.ndarray, label: str | None) -> np.ndarray:
    h, w = image.shape[:2]
    if w > GRID_PANEL_MAX_WIDTH:
        size = (GRID_PANEL_MAX_WIDTH, round(h * GRID_PANEL_MAX_WIDTH / w))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    image = np.ascontiguousarray(image)
    if label:
        cv2.putText(image, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def sample_grid(model: CycleGan, images: list[np.ndarray], target: str) -> np.ndarray:
    """Rows of held-out ``day | G_A(day) | G_B(G_A(day))`` (RGB uint8)."""
    fake = translate_arrays(model.nets["G_A"], images, model.device)
    rec = translate_arrays(model.nets["G_B"], fake, model.device)
    rows = []
    for i, (a, f, r) in enumerate(zip(images, fake, rec)):
        labels = ("day", f"-> {target}", "cycled") if i == 0 else (None, None, None)
        rows.append(np.concatenate([_panel(x, lab) for x, lab in zip((a, f, r), labels)], axis=1))
    return np.concatenate(rows, axis=0)


@dataclass(frozen=True)
class Heldout:
    """Held-out images and the fixed reference statistics of the distance check (:mod:`.stats`)."""

    day: list[np.ndarray]
    target: SetStats
    before: dict[str, float]  # day vs target
    floor: dict[str, float] | None  # target train vs target test

    @classmethod
    def build(cls, dom: Domains) -> "Heldout | None":
        if not dom.a_test or not dom.b_test:
            return None
        day = [read_rgb(p) for p in dom.a_test]
        target = SetStats.of(read_rgb(p) for p in dom.b_test)
        train_b = SetStats.of(read_rgb(p) for p in dom.b_train[:: max(1, len(dom.b_train) // len(dom.b_test))])
        return cls(day, target, distances(SetStats.of(day), target), distances(train_b, target))

    def after(self, model: CycleGan, limit: int | None = None) -> dict[str, float]:
        """Translated held-out day vs held-out target (``limit``: evenly spaced subset of the day images)."""
        day = self.day
        if limit is not None and len(day) > limit:
            day = [day[i] for i in np.linspace(0, len(day) - 1, limit).round().astype(int)]
        return distances(SetStats.of(translate_arrays(model.nets["G_A"], day, model.device)), self.target)


# --------------------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------------------


def _eval_epochs(total: int) -> set[int]:
    return {int(e) for e in np.linspace(1, total, min(EVAL_POINTS, total)).round()} | {total}


def _open_live(out: Path, resume: bool):
    from dvclive import Live  # imported here: dvclive is slow to import and only the stage needs it

    return Live(str(out / LIVE_DIR), resume=resume, dvcyaml=False, save_dvc_exp=False, report=None)


def run_train(
    prof: GanProfile,
    dom: Domains,
    out: Path,
    *,
    seed: int,
    target: str,
    meta: dict,
    resume: bool = False,
    device: str = "cpu",
    progress: Callable[[str], None] = lambda _: None,
) -> dict:
    """Train one CycleGAN into ``out``; returns the summary (timings, losses, held-out distances).

    The run works in :func:`work_folder` (beside ``out``, not a DVC output: DVC neither caches nor deletes
    it, so ``resume`` finds its ``train_state.pt`` after a kill) and replaces ``out`` with it at the end,
    so ``out`` is complete or absent, never half-written."""
    final = Path(out)
    out = work_folder(final)
    state_path = out / STATE_FILE
    if resume and not state_path.exists():
        progress(f"{state_path}: no saved state (never started, or finished): training from scratch")
        resume = False
    if not resume and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    dev = torch.device(device)
    torch.manual_seed(seed)
    model = CycleGan(prof, dev)
    start = 1
    if resume and state_path.exists():
        start = model.load(load_checkpoint(state_path)) + 1  # weights_only, CheckpointError if refused
        progress(f"resuming after epoch {start - 1}")
    src_a, src_b = ImageSource(dom.a_train), ImageSource(dom.b_train)
    heldout = Heldout.build(dom)
    grid_images = (
        [heldout.day[i] for i in np.linspace(0, len(heldout.day) - 1, prof.sample_images).round().astype(int)]
        if heldout and prof.sample_images
        else [src_a[i] for i in range(min(prof.sample_images, len(src_a)))]
    )
    total, eval_at = prof.total_epochs, _eval_epochs(prof.total_epochs)
    t0 = time.perf_counter()
    train_seconds, images_seen, last = 0.0, 0, {}
    with _open_live(out, resume) as live:
        for epoch in range(start, total + 1):
            lr = prof.lr * lr_factor(epoch, prof.n_epochs, prof.n_epochs_decay)
            model.set_lr(lr)
            order = np.random.default_rng([seed, epoch, STREAM_ORDER])
            augment = np.random.default_rng([seed, epoch, STREAM_AUGMENT])
            model.pool_a.rng = np.random.default_rng([seed, epoch, STREAM_POOL_A])
            model.pool_b.rng = np.random.default_rng([seed, epoch, STREAM_POOL_B])
            a_idx, b_idx = epoch_indices(order, len(src_a), len(src_b), prof.batch_size, prof.iterations_per_epoch)
            sums: dict[str, float] = {}
            te = time.perf_counter()
            for ia, ib in zip(a_idx, b_idx):
                real_a = to_tensor(np.stack([preprocess(src_a[i], prof, augment) for i in ia])).to(dev)
                real_b = to_tensor(np.stack([preprocess(src_b[i], prof, augment) for i in ib])).to(dev)
                for k, v in model.step(real_a, real_b).items():
                    sums[k] = sums.get(k, 0.0) + v
            train_seconds += time.perf_counter() - te
            images_seen += a_idx.size
            last = {k: v / len(a_idx) for k, v in sums.items()}
            live.step = epoch
            for k, v in sorted(last.items()):
                live.log_metric(f"loss/{k}", v)
            live.log_metric("lr", lr)
            if heldout is not None and epoch in eval_at:
                for k, v in heldout.after(model, EVAL_SUBSET).items():
                    live.log_metric(f"heldout/{k}", v)
            if grid_images and (epoch % prof.sample_every == 0 or epoch == total):
                live.log_image(f"samples/{epoch:03d}.png", sample_grid(model, grid_images, target))
            for name, net in model.nets.items():
                _save(net.state_dict(), out / checkpoint_name(name))
            _save(model.state(epoch), state_path)
            live.make_summary()
            progress(f"epoch {epoch}/{total} lr {lr:.2e} " + " ".join(f"{k} {v:.3f}" for k, v in sorted(last.items())))
        summary = _summary(model, prof, dom, heldout, meta, last, train_seconds, images_seen, time.perf_counter() - t0)
        if heldout is not None:  # no timings in OUT: a retrained deterministic run leaves OUT byte-identical
            live.summary["heldout"] = {k: summary["heldout"][k] for k in ("before", "after", "floor")}
    record = _train_record(prof, dom, meta, model)
    atomic_write_text(out / TRAIN_FILE, json.dumps(record, indent=2, sort_keys=True) + "\n")
    state_path.unlink(missing_ok=True)
    replace_folder(out, final)
    return summary


def work_folder(out: Path) -> Path:
    """Where a run into ``out`` keeps its files until it finishes: ``<parent>/.<name>.resume``."""
    return out.with_name(f".{out.name}.resume")


def _train_record(prof: GanProfile, dom: Domains, meta: dict, model: CycleGan) -> dict:
    """What ``train.json`` records: inputs, profile and network sizes (no timings: reproducible)."""
    return meta | {
        "profile": to_dict(prof),
        "images": {"A_train": len(dom.a_train), "B_train": len(dom.b_train), "A_test": len(dom.a_test),
                   "B_test": len(dom.b_test)},
        "parameters": {name: count_parameters(net) for name, net in model.nets.items()},
        "checkpoints": {name: checkpoint_name(name) for name in NET_NAMES},
    }


def _summary(model, prof, dom, heldout, meta, last, train_seconds, images_seen, seconds) -> dict:
    summary = meta | {
        "epochs": prof.total_epochs,
        "images_seen": images_seen,
        "seconds": round(seconds, 2),
        "train_seconds": round(train_seconds, 2),
        "train_images_per_second": round(images_seen / max(train_seconds, 1e-9), 2),
        "final_losses": {k: round(v, 5) for k, v in sorted(last.items())},
        "parameters": {name: count_parameters(net) for name, net in model.nets.items()},
    }
    if heldout is not None:
        after = heldout.after(model)
        summary["heldout"] = {
            "images": {"day": len(dom.a_test), "target": len(dom.b_test)},
            "before": heldout.before,
            "after": after,
            "floor": heldout.floor,
            "ratio_after_before": {k: round(after[k] / max(heldout.before[k], 1e-12), 4) for k in after},
        }
    return summary
