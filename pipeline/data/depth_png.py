"""16-bit PNG depth maps: ``value = round(depth_m * 256)``, ``0`` = no depth (the KITTI / ADDS convention).

One step is 1/256 m = 3.9 mm (a rounding error of at most 2 mm: 0.1 % at 2 m and less beyond); the largest
storable depth is 65535/256 = 255.996 m, and deeper values are stored as 0. Used for every depth map the
project writes: the RobotCar test GT of the extractor and the exact GT of the synthetic world
(``synthetic_gt/depth/<id>.png``).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline.data.errors import DataError, truncated_image

#: value = round(depth * DEPTH_PNG_SCALE); 0 = invalid.
DEPTH_PNG_SCALE = 256.0
DEPTH_PNG_MAX_VALUE = np.iinfo(np.uint16).max
#: Rounding to the nearest step: floor(d * 256 + 0.5).
_ROUND_HALF_UP = 0.5
#: PNG encoder parameters (all lossless and fixed, so the bytes are deterministic). Sparse maps (lidar GT,
#: mostly zeros): OpenCV's speed-tuned default (level 1, RLE, SUB filter), 2x faster than an explicit
#: level 1 there. Dense maps (rendered GT): an explicit zlib level 1, 5x smaller than the default at the
#: same speed (0.11 vs 0.54 MB for a 1280x960 synthetic frame, ~18 ms either way).
SPARSE_DEPTH_PNG_PARAMS: tuple[int, ...] = ()
DENSE_DEPTH_PNG_PARAMS: tuple[int, ...] = (cv2.IMWRITE_PNG_COMPRESSION, 1)


def quantise_depth(depth: np.ndarray) -> np.ndarray:
    """Float depth (m, <= 0 or non-finite = invalid) -> uint16 ``round(depth * 256)``; too far -> 0."""
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    q = np.zeros(d.shape, dtype=np.float64)
    q[valid] = np.floor(d[valid] * DEPTH_PNG_SCALE + _ROUND_HALF_UP)
    q[q > DEPTH_PNG_MAX_VALUE] = 0
    return q.astype(np.uint16)


def encode_depth_png(depth_m: np.ndarray, params: tuple[int, ...] = SPARSE_DEPTH_PNG_PARAMS) -> bytes:
    """The stored file: 16-bit PNG of :func:`quantise_depth`."""
    return encode_quantised_png(quantise_depth(depth_m), params)


def encode_quantised_png(values: np.ndarray, params: tuple[int, ...] = SPARSE_DEPTH_PNG_PARAMS) -> bytes:
    """16-bit PNG of already quantised depth (:func:`quantise_depth`)."""
    if values.dtype != np.uint16 or values.ndim != 2:
        raise ValueError(f"expected a 2-D uint16 depth image, got {values.dtype} {values.shape}")
    ok, buf = cv2.imencode(".png", values, list(params))
    if not ok:  # pragma: no cover - cv2 failure
        raise OSError("PNG encoding of a depth map failed")
    return buf.tobytes()


def decode_depth_png(path: str | Path) -> np.ndarray:
    """Read a 16-bit depth PNG (ours, ADDS's or KITTI's) -> float32 metres, 0 = invalid."""
    p = Path(path)
    data = np.fromfile(p, dtype=np.uint8) if p.is_file() else None
    if data is None:
        raise DataError(f"{p}: expected a 16-bit depth PNG, got no such file")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    cut = truncated_image(data) if img is not None else None
    if img is None or img.dtype != np.uint16 or img.ndim != 2 or cut:
        what = "an undecodable file" if img is None else cut or f"dtype {img.dtype} shape {img.shape}"
        raise DataError(f"{p}: expected a single-channel 16-bit depth PNG (depth * 256), got {what}")
    return (img.astype(np.float32) / np.float32(DEPTH_PNG_SCALE)).astype(np.float32)
