"""Reading extracted images as network inputs: one definition for training, evaluation and prediction.

The network sees RGB float32 in [0, 1] at its input size, resized from the stored image with
``cv2.INTER_AREA`` (Monodepth2 resizes with PIL's antialiasing filter; area is OpenCV's equivalent for
downscaling).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline.data.errors import DataError

#: uint8 full scale
MAX_PIXEL_VALUE = 255.0


def read_bgr(path: str | Path) -> np.ndarray:
    """uint8 ``(H, W, 3)`` BGR of an image file; DataError naming the file if it is missing or unreadable."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DataError(f"{path}: missing or unreadable image (re-run `dvc repro` to restore it)")
    return image


def read_rgb(path: str | Path) -> np.ndarray:
    """uint8 ``(H, W, 3)`` RGB of an image file (for figures)."""
    return cv2.cvtColor(read_bgr(path), cv2.COLOR_BGR2RGB)


def network_rgb(bgr: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """float32 ``(H, W, 3)`` RGB in [0, 1] of a BGR uint8 image, area-resized to ``size`` = (W, H)."""
    w, h = size
    if bgr.shape[:2] != (h, w):
        bgr = cv2.resize(bgr, (w, h), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / MAX_PIXEL_VALUE


def load_rgb(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """An image file as float32 ``(H, W, 3)`` RGB in [0, 1] at ``size`` = (W, H)."""
    return network_rgb(read_bgr(path), size)
