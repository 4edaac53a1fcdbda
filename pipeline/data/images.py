"""Reading extracted images as network inputs: one definition for training, evaluation and prediction.

The network sees RGB float32 in [0, 1] at its input size, resized from the stored image with
``cv2.INTER_AREA`` (Monodepth2 resizes with PIL's antialiasing filter; area is OpenCV's equivalent for
downscaling).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline.data.errors import DataError, truncated_image

#: uint8 full scale
MAX_PIXEL_VALUE = 255.0


def read_bgr(path: str | Path, kind: str = "PNG/JPEG image") -> np.ndarray:
    """uint8 ``(H, W, 3)`` BGR of an image file; a one-line DataError naming the file (and ``kind``, what it
    should be) if it is missing, empty or undecodable. The one image decoder of every stage."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: expected a {kind} file, got none (re-run the stage that writes it)")
    data = np.fromfile(path, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if image is None:
        raise DataError(f"{path}: expected a decodable {kind}, got {data.size} undecodable bytes")
    cut = truncated_image(data)
    if cut:
        raise DataError(f"{path}: expected a complete {kind}, got {cut}")
    return image


def read_rgb(path: str | Path) -> np.ndarray:
    """uint8 ``(H, W, 3)`` RGB (C-contiguous) of an image file."""
    return np.ascontiguousarray(read_bgr(path)[..., ::-1])


def network_rgb(bgr: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """float32 ``(H, W, 3)`` RGB in [0, 1] of a BGR uint8 image, area-resized to ``size`` = (W, H)."""
    w, h = size
    if bgr.shape[:2] != (h, w):
        bgr = cv2.resize(bgr, (w, h), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / MAX_PIXEL_VALUE


def load_rgb(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """An image file as float32 ``(H, W, 3)`` RGB in [0, 1] at ``size`` = (W, H)."""
    return network_rgb(read_bgr(path), size)
