"""Distribution distances between image sets: does a translation move day images towards the target?

* ``hist_w1``: per channel, the 1-D Wasserstein (earth mover's) distance between the two sets' pooled
  256-bin intensity histograms, ``sum_k |CDF_a(k) - CDF_b(k)| / 255`` (in units of full-scale
  intensity, 0..1), averaged over R, G, B. It is 0 for equal distributions and equals the mean
  intensity gap when one distribution is a shift of the other.
* ``luma_gap``: absolute difference of the sets' mean Rec. 601 luma ``0.299 R + 0.587 G + 0.114 B``
  (0..1): night is darker.
* ``saturation_gap``: absolute difference of the sets' mean HSV saturation ``(max - min) / max`` (0..1):
  rain is overcast and grey (no blue sky), which the intensity histograms barely see.
* ``contrast_gap``: absolute difference of the sets' mean per-image luma standard deviation (0..1):
  a short GAN run tends to flatten its output, which this exposes.

Both are cheap, have no learned component, and are reported for three comparisons: day vs target
(before), translated day vs target (after), and the target's train vs test images (the floor a perfect
translation could reach given that the held-out scenes differ).
"""

from __future__ import annotations

from typing import Iterable

import cv2
import numpy as np

BINS = 256
LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114])


class SetStats:
    """Accumulates per-channel histograms and the luma sum of a stream of RGB uint8 images."""

    def __init__(self) -> None:
        self.hist = np.zeros((3, BINS), dtype=np.int64)
        self.luma_sum = 0.0
        self.saturation_sum = 0.0
        self.contrast_sum = 0.0
        self.images = 0
        self.pixels = 0

    def add(self, image: np.ndarray) -> None:  # (H, W, 3) uint8
        flat = image.reshape(-1, 3)
        for c in range(3):
            self.hist[c] += np.bincount(flat[:, c], minlength=BINS)
        luma = flat.astype(np.float64) @ LUMA_WEIGHTS
        self.luma_sum += float(luma.sum())
        self.contrast_sum += float(luma.std())
        self.images += 1
        self.saturation_sum += float(cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)[..., 1].sum())
        self.pixels += flat.shape[0]

    @classmethod
    def of(cls, images: Iterable[np.ndarray]) -> "SetStats":
        s = cls()
        for im in images:
            s.add(im)
        return s

    @property
    def mean_luma(self) -> float:
        return self.luma_sum / max(self.pixels, 1) / 255.0

    @property
    def mean_saturation(self) -> float:
        return self.saturation_sum / max(self.pixels, 1) / 255.0

    @property
    def mean_contrast(self) -> float:
        return self.contrast_sum / max(self.images, 1) / 255.0


def hist_w1(a: SetStats, b: SetStats) -> float:
    cdf_a = np.cumsum(a.hist, axis=1) / np.maximum(a.hist.sum(axis=1, keepdims=True), 1)
    cdf_b = np.cumsum(b.hist, axis=1) / np.maximum(b.hist.sum(axis=1, keepdims=True), 1)
    return float(np.abs(cdf_a - cdf_b).sum(axis=1).mean() / (BINS - 1))


def distances(a: SetStats, b: SetStats) -> dict[str, float]:
    return {
        "hist_w1": round(hist_w1(a, b), 6),
        "luma_gap": round(abs(a.mean_luma - b.mean_luma), 6),
        "saturation_gap": round(abs(a.mean_saturation - b.mean_saturation), 6),
        "contrast_gap": round(abs(a.mean_contrast - b.mean_contrast), 6),
    }
