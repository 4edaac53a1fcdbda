"""Monodepth2's training augmentation (mono_dataset.py), written for tensors and an explicit RNG.

One draw per sample is applied to every frame of it (target, sources and the hard view), so the
photometric relations between frames survive. Colour jitter is applied to the network inputs only; the
losses use the un-jittered images (Monodepth2's ``color`` vs ``color_aug``). The horizontal flip
applies to all images and mirrors the intrinsics and poses (:func:`flip_intrinsics`, :func:`flip_pose`).

The jitter is ColorJitter's: brightness, contrast, saturation and hue factors drawn uniformly from the
configured ranges, applied in a random order, each clamped to [0, 1] (torchvision semantics: contrast
blends with the mean grey level, saturation with the grey image, hue rotates the HSV hue by
``factor`` turns).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline.config import AugmentConfig

#: ITU-R 601 luma weights (torchvision rgb_to_grayscale)
LUMA = (0.299, 0.587, 0.114)


@dataclass(frozen=True)
class AugmentDraw:
    """The augmentation of one sample (all frames): colour factors (None: no jitter) and the flip."""

    colour: tuple[tuple[str, float], ...] | None
    flip: bool


def draw_augmentation(cfg: AugmentConfig, rng: np.random.Generator, enabled: bool = True) -> AugmentDraw:
    """Monodepth2: jitter with p = colour_probability, flip with p = flip_probability."""
    if not enabled:
        return AugmentDraw(None, False)
    colour = None
    do_colour = rng.random() < cfg.colour_probability
    factors = {
        "brightness": rng.uniform(*cfg.brightness),
        "contrast": rng.uniform(*cfg.contrast),
        "saturation": rng.uniform(*cfg.saturation),
        "hue": rng.uniform(*cfg.hue),
    }
    order = rng.permutation(4)
    if do_colour:
        names = list(factors)
        colour = tuple((names[i], float(factors[names[i]])) for i in order)
    flip = bool(rng.random() < cfg.flip_probability)
    return AugmentDraw(colour, flip)


def _grey(img: torch.Tensor) -> torch.Tensor:
    w = img.new_tensor(LUMA).view(*([1] * (img.dim() - 3)), 3, 1, 1)
    return (img * w).sum(-3, keepdim=True)


def rgb_to_hsv(img: torch.Tensor) -> torch.Tensor:
    """(..., 3, H, W) RGB in [0, 1] -> HSV with every channel in [0, 1]."""
    r, g, b = img.unbind(-3)
    maxc, _ = img.max(-3)
    minc, _ = img.min(-3)
    delta = maxc - minc
    s = torch.where(maxc > 0, delta / maxc.clamp_min(1e-12), torch.zeros_like(maxc))
    safe = torch.where(delta > 0, delta, torch.ones_like(delta))
    rc, gc, bc = (maxc - r) / safe, (maxc - g) / safe, (maxc - b) / safe
    h = torch.where(maxc == r, bc - gc, torch.where(maxc == g, 2.0 + rc - bc, 4.0 + gc - rc))
    h = torch.where(delta > 0, (h / 6.0) % 1.0, torch.zeros_like(h))
    return torch.stack([h, s, maxc], -3)


def hsv_to_rgb(hsv: torch.Tensor) -> torch.Tensor:
    h, s, v = hsv.unbind(-3)
    i = torch.floor(h * 6.0)
    f = h * 6.0 - i
    i = i.long() % 6
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    table = torch.stack([
        torch.stack([v, q, p, p, t, v], -1),
        torch.stack([t, v, v, q, p, p], -1),
        torch.stack([p, p, t, v, v, q], -1),
    ], -4)  # (..., 3, H, W, 6)
    return torch.gather(table, -1, i.unsqueeze(-3).unsqueeze(-1).expand(*table.shape[:-1], 1)).squeeze(-1)


def colour_jitter(img: torch.Tensor, colour: tuple[tuple[str, float], ...]) -> torch.Tensor:
    """Apply the drawn factors in order to (..., 3, H, W) images in [0, 1]."""
    for name, f in colour:
        if name == "brightness":
            img = (img * f).clamp(0, 1)
        elif name == "contrast":
            mean = _grey(img).mean(dim=(-2, -1), keepdim=True)
            img = (f * img + (1 - f) * mean).clamp(0, 1)
        elif name == "saturation":
            img = (f * img + (1 - f) * _grey(img)).clamp(0, 1)
        elif name == "hue":
            hsv = rgb_to_hsv(img)
            hsv = torch.stack([(hsv[..., 0, :, :] + f) % 1.0, hsv[..., 1, :, :], hsv[..., 2, :, :]], -3)
            img = hsv_to_rgb(hsv).clamp(0, 1)
        else:  # pragma: no cover - AugmentDraw is built here only
            raise ValueError(f"unknown colour operation {name}")
    return img


def flip_intrinsics(fx: float, fy: float, cx: float, cy: float, width: int) -> tuple[float, float, float, float]:
    """Mirror u -> (W - 1) - u (pixel centres at integers)."""
    return fx, fy, (width - 1) - cx, cy


def flip_pose(t_world_cam: np.ndarray) -> np.ndarray:
    """A mirrored image is seen by a camera whose x axis is negated: ``S T S`` with S = diag(-1, 1, 1, 1).

    Applied to every camera-to-world pose of a sample, relative poses ``inv(T_s) T_t`` become
    ``S inv(T_s) T_t S``, the motion that explains the mirrored images."""
    s = np.diag([-1.0, 1.0, 1.0, 1.0])
    return s @ t_world_cam @ s
