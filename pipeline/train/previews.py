"""Depth previews for dvclive: the hard input above its colour-mapped disparity."""

from __future__ import annotations

import cv2
import numpy as np
import torch


def colourise(disp: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(H, W) disparity -> (H, W, 3) uint8 RGB with the magma colour map (robust 5-95 % range)."""
    lo = float(np.percentile(disp, 5)) if lo is None else lo
    hi = float(np.percentile(disp, 95)) if hi is None else hi
    norm = np.clip((disp - lo) / max(hi - lo, 1e-12), 0, 1)
    bgr = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_MAGMA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def preview(image: torch.Tensor, disp: torch.Tensor) -> np.ndarray:
    """(3, H, W) image in [0, 1] and (1, h, w) disparity -> (2H, W, 3) uint8 panel."""
    img = (image.detach().float().clamp(0, 1).permute(1, 2, 0).cpu().numpy() * 255).astype(np.uint8)
    d = disp.detach().float()[0].cpu().numpy()
    if d.shape != img.shape[:2]:
        d = cv2.resize(d, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_LINEAR)
    return np.concatenate([img, colourise(d)], 0)
