"""Translation score: translated day frames against the same frames rendered under the target condition.

A translator ``day -> night`` is good when its output looks like the night image OF THE SAME FRAME. Only
the synthetic world has such paired renders (:mod:`pipeline.data.paired_renders`: one frame rendered
under several conditions, processed as the extraction processes raw frames, so a translator sees them
as it sees its inputs). Per frame, with intensities in [0, 1]:

* ``mae``: mean ``|translated - target|`` over pixels and the three channels (0 = identical);
* ``ssim``: mean structural similarity of the luma (Rec. 601) of the two images (Wang et al. 2004:
  Gaussian window of sigma 1.5 px, ``C1 = (0.01)^2``, ``C2 = (0.03)^2``; 1 = identical);

each averaged over frames, for the translator and two baselines that need no training:

* ``identity``: the source frame itself (what doing nothing scores);
* ``histogram_match``: each channel of the source frame remapped so that its histogram matches the pooled
  histogram of the target condition's TRAINING images (the set a GAN learns from, never the paired
  targets): the best a global, per-channel tone curve can do.

``mae_skill = 1 - mae(translator) / mae(identity)``: the share of the day-to-target error the translator
removes (1 = perfect, 0 = no better than the day frame, negative = worse). On real data there are no
paired renders, and the score is absent with the reason.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np
import pandas as pd
import torch

from pipeline.config import SOURCE_CONDITION
from pipeline.data import paired_renders
from pipeline.data.images import read_rgb
from pipeline.models.cyclegan import load_generator
from pipeline.translation.domains import condition_of, domains
from pipeline.translation.stats import BINS, LUMA_WEIGHTS, SetStats
from pipeline.translation.train import checkpoint_name
from pipeline.translation.translate import translate_batch

#: SSIM constants (Wang et al. 2004) for intensities in [0, 1] and the Gaussian window's sigma (px)
SSIM_C1, SSIM_C2, SSIM_SIGMA_PX = 0.01**2, 0.03**2, 1.5
#: at most this many training images (evenly spaced) form the histogram-match reference
REFERENCE_MAX_IMAGES = 200
FULL_SCALE = 255.0

Translate = Callable[[list[np.ndarray]], list[np.ndarray]]


def histogram_match(image: np.ndarray, reference_hist: np.ndarray) -> np.ndarray:
    """Remap each channel of an RGB uint8 image so its histogram matches ``reference_hist`` ``(3, 256)``.

    Level ``v`` of a channel goes to the smallest level ``w`` with ``CDF_ref(w) >= CDF_image(v)``
    (classical histogram specification; monotone, so the image's ordering of intensities is kept)."""
    out = np.empty_like(image)
    for c in range(3):
        own = np.bincount(image[..., c].ravel(), minlength=BINS).astype(np.float64)
        cdf_own = np.cumsum(own) / own.sum()
        ref = reference_hist[c].astype(np.float64)
        cdf_ref = np.cumsum(ref) / max(ref.sum(), 1.0)
        lut = np.clip(np.searchsorted(cdf_ref, cdf_own - 1e-12, side="left"), 0, BINS - 1).astype(np.uint8)
        out[..., c] = lut[image[..., c]]
    return out


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    """Mean SSIM of the luma of two RGB uint8 images (module docstring)."""
    x = a.astype(np.float64) @ LUMA_WEIGHTS / FULL_SCALE
    y = b.astype(np.float64) @ LUMA_WEIGHTS / FULL_SCALE

    def blur(z):
        return cv2.GaussianBlur(z, (0, 0), SSIM_SIGMA_PX, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    vx, vy, cxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
    s = ((2 * mx * my + SSIM_C1) * (2 * cxy + SSIM_C2)) / ((mx * mx + my * my + SSIM_C1) * (vx + vy + SSIM_C2))
    return float(s.mean())


def frame_errors(pred: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """``mae`` and ``ssim`` of one RGB uint8 prediction against its target (same size)."""
    if pred.shape != target.shape:
        raise ValueError(f"prediction {pred.shape} and target {target.shape} differ in size")
    mae = float(np.abs(pred.astype(np.float64) - target.astype(np.float64)).mean() / FULL_SCALE)
    return {"mae": mae, "ssim": ssim(pred, target)}


def mean_errors(preds: Sequence[np.ndarray], targets: Sequence[np.ndarray]) -> dict[str, float]:
    """:func:`frame_errors` averaged over frames (rounded)."""
    rows = [frame_errors(p, t) for p, t in zip(preds, targets)]
    return {k: round(float(np.mean([r[k] for r in rows])), 5) for k in ("mae", "ssim")}


def score(translate: Translate, sources: Sequence[np.ndarray], targets: Sequence[np.ndarray],
          reference_hist: np.ndarray) -> dict:
    """The translator's errors against the paired targets beside the identity and histogram-match baselines."""
    sources, targets = list(sources), list(targets)
    out = {
        "translator": mean_errors(translate(sources), targets),
        "identity": mean_errors(sources, targets),
        "histogram_match": mean_errors([histogram_match(s, reference_hist) for s in sources], targets),
        "frames": len(sources),
    }
    ident = out["identity"]["mae"]
    out["mae_skill"] = {k: round(1 - out[k]["mae"] / ident, 4) if ident > 0 else None
                        for k in ("translator", "histogram_match")}
    return out


def reference_histogram(paths: Sequence[Path]) -> np.ndarray:
    """Pooled per-channel histogram ``(3, 256)`` of at most :data:`REFERENCE_MAX_IMAGES` evenly spaced images."""
    paths = list(paths)
    if len(paths) > REFERENCE_MAX_IMAGES:
        paths = [paths[i] for i in np.linspace(0, len(paths) - 1, REFERENCE_MAX_IMAGES).round().astype(int)]
    return SetStats.of(read_rgb(p) for p in paths).hist


def read_paired(folder: Path, record: dict, condition: str) -> list[np.ndarray]:
    """The paired frames of ``condition`` (RGB uint8, in the record's frame order)."""
    return [read_rgb(paired_renders.image_path(folder, condition, f, record["image_ext"])) for f in record["frames"]]


def unavailable_reason(record: dict, condition: str, raw_root: Path) -> str | None:
    """Why paired renders cannot score a translator trained on the frames of ``raw_root``; None when they can."""
    if Path(record["raw_root"]).resolve() != Path(raw_root).resolve():
        return (f"the frames come from {raw_root}, the paired renders from the synthetic tree {record['raw_root']}: "
                "real data has no paired renders")
    if condition not in record["conditions"]:
        return f"the paired renders hold no {condition!r} frames (conditions: {record['conditions']})"
    return None


def generator_translate(checkpoint: Path, device: str = "cpu", batch_size: int = 4) -> Translate:
    """A :data:`Translate` that runs a generator checkpoint over images in batches of ``batch_size``."""
    dev = torch.device(device)
    net = load_generator(checkpoint).to(dev)

    def run(images: list[np.ndarray]) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for i in range(0, len(images), batch_size):
            out += translate_batch(net, images[i : i + batch_size], dev)
        return out

    return run


def score_gan(model_dir: Path, paired_dir: Path, frames_dir: Path, df: pd.DataFrame, target: str, raw_root: Path,
              device: str = "cpu", batch_size: int = 4) -> dict:
    """Score a trained CycleGAN folder on a dataset's paired renders, both ways.

    ``to_target``: ``G_A`` on the day frames against the target condition's renders (histogram reference: the
    target's training images); ``to_day``: ``G_B`` on the target renders against the day frames (reference:
    the day training images). ``raw_root``: the raw tree the frames in ``frames_dir`` were extracted from."""
    condition = condition_of(target)
    record = paired_renders.read_record(paired_dir)
    reason = unavailable_reason(record, condition, raw_root)
    if reason is not None:
        return {"available": False, "reason": reason}
    dom = domains(df, frames_dir, target)
    day = read_paired(paired_dir, record, SOURCE_CONDITION)
    hard = read_paired(paired_dir, record, condition)
    out: dict = {"available": True, "condition": condition, "paired_source": record.get("source"),
                 "processing": record.get("processing")}
    for name, net, sources, targets, reference in (("to_target", "G_A", day, hard, dom.b_train),
                                                   ("to_day", "G_B", hard, day, dom.a_train)):
        translate = generator_translate(Path(model_dir) / checkpoint_name(net), device, batch_size)
        out[name] = score(translate, sources, targets, reference_histogram(reference))
    return out
