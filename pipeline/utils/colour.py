"""Colour-mapped depth images for previews and prediction outputs."""

from __future__ import annotations

import cv2
import numpy as np


def colourise(disp: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(H, W) disparity -> (H, W, 3) uint8 RGB with the magma colour map (robust 5-95 % range)."""
    lo = float(np.percentile(disp, 5)) if lo is None else lo
    hi = float(np.percentile(disp, 95)) if hi is None else hi
    norm = np.clip((disp - lo) / max(hi - lo, 1e-12), 0, 1)
    bgr = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_MAGMA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
