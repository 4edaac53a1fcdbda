"""Pinhole camera geometry in numpy: backprojection, projection and inverse warping.

Convention: pixel (u, v) with integer values at pixel centres, camera axes x right, y down,
z forward; ``T_a_b`` (4x4) maps points from frame b to frame a.
"""

from __future__ import annotations

import cv2
import numpy as np


def pixel_grid(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) coordinates of every pixel centre, each (H, W) float64."""
    return np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))


def backproject(depth: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Camera-frame points (H, W, 3) of a z-depth map (H, W) through intrinsics ``k``."""
    u, v = pixel_grid(*depth.shape)
    z = depth.astype(np.float64)
    return np.stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z], -1)


def project(points: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v) and depth z of camera-frame points (..., 3)."""
    z = points[..., 2]
    safe = np.where(np.abs(z) > 1e-9, z, 1e-9)
    return k[0, 0] * points[..., 0] / safe + k[0, 2], k[1, 1] * points[..., 1] / safe + k[1, 2], z


def transform(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to points (..., 3)."""
    return points @ t[:3, :3].T + t[:3, 3]


def inverse_warp(
    source: np.ndarray,
    depth_target: np.ndarray,
    k_target: np.ndarray,
    k_source: np.ndarray,
    t_source_target: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Synthesise the target view from ``source`` using the target's depth and the relative pose.

    Returns ``(warped (H, W, C) float32, valid (H, W) bool)``: valid where the target depth is known
    (> 0) and the point lands in front of the source camera and inside its image.
    """
    h, w = depth_target.shape
    pts = transform(t_source_target, backproject(depth_target, k_target))
    u, v, z = project(pts, k_source)
    hs, ws = source.shape[:2]
    valid = (depth_target > 0) & (z > 1e-3) & (u >= 0) & (u <= ws - 1) & (v >= 0) & (v <= hs - 1)
    warped = cv2.remap(
        source.astype(np.float32),
        u.astype(np.float32),
        v.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    if warped.ndim == 2:
        warped = warped[..., None]
    return warped, valid
