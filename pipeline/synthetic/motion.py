"""Motion blur from the exact optical flow of the ego motion over the exposure.

The camera integrates light for the exposure time ``T`` centred on the frame time (global shutter).  At an
instant ``dt`` in ``[-T/2, T/2]`` the pixel ``x`` sees what the frame at ``dt = 0`` shows at
``x - f_dt(x)``, where ``f_dt`` is the optical flow from the frame pose to the pose ``dt`` later: each pixel's
3-D point (its GT depth along its ray, in the frame's camera) is moved into the camera at ``pose_at(dt)``
and projected; sky pixels are directions at infinity and move with the rotation only.  The blurred image is
the mean over taps at evenly spaced instants; their number grows with the longest flow (one tap per pixel
of motion, at most ``max_taps``).  The ground-truth depth stays that of the frame time (mid-exposure).
Moving cars are blurred with the ego motion only.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np


def _pixel_grid(h: int, w: int, step: int = 1):
    v, u = np.mgrid[0:h:step, 0:w:step].astype(np.float32)
    return u, v


def flow(depth: np.ndarray, k: np.ndarray, t_world_cam: np.ndarray, t_world_cam_dt: np.ndarray, step: int = 1):
    """(H,W,2) flow (pixels) of every ``step``-th pixel from the pose ``t_world_cam`` to ``t_world_cam_dt``;
    ``depth`` is the z-depth (0 = sky, at infinity)."""
    u, v = _pixel_grid(*depth.shape, step)
    z = depth[::step, ::step]
    x = (u - np.float32(k[0, 2])) / np.float32(k[0, 0])
    y = (v - np.float32(k[1, 2])) / np.float32(k[1, 1])
    rel = (np.linalg.inv(t_world_cam_dt) @ t_world_cam).astype(np.float32)  # frame camera -> camera at dt
    sky = z <= 0
    zz = np.where(sky, np.float32(1.0), z)  # on the sky the point is the ray direction, moved by rotation only
    on_ground = np.where(sky, np.float32(0.0), np.float32(1.0))
    moved = [rel[i, 0] * x * zz + rel[i, 1] * y * zz + rel[i, 2] * zz + rel[i, 3] * on_ground for i in range(3)]
    zs = np.where(np.abs(moved[2]) < 1e-6, np.float32(1e-6), moved[2])
    u2 = np.float32(k[0, 0]) * moved[0] / zs + np.float32(k[0, 2])
    v2 = np.float32(k[1, 1]) * moved[1] / zs + np.float32(k[1, 2])
    return np.stack([u2 - u, v2 - v], -1)


def blur_taps(exposure_s: float, n: int) -> np.ndarray:
    """Instants (s, relative to the frame time) of ``n`` evenly spaced taps over the exposure."""
    return exposure_s * ((np.arange(n) + 0.5) / n - 0.5)


def motion_blur(
    img: np.ndarray,
    depth: np.ndarray,
    k: np.ndarray,
    t_world_cam: np.ndarray,
    pose_at: Callable[[float], np.ndarray] | None,
    exposure_s: float,
    max_taps: int,
) -> np.ndarray:
    """``img`` (H,W,C) averaged over the exposure along the exact ego-motion flow (``pose_at`` None: static)."""
    if pose_at is None or exposure_s <= 0:
        return img
    h, w = depth.shape
    # The longest streak, from a coarse grid of pixels, sets the number of taps (one per pixel of motion).
    ends = [flow(depth, k, t_world_cam, pose_at(dt), step=4) for dt in (-exposure_s / 2, exposure_s / 2)]
    longest = float(np.abs(ends[1] - ends[0]).max())
    n = int(np.clip(np.ceil(longest), 1, max_taps))
    if n == 1:
        return img
    u, v = _pixel_grid(h, w)
    out = np.zeros_like(img)
    for dt in blur_taps(exposure_s, n):
        f = flow(depth, k, t_world_cam, pose_at(float(dt)))
        out += cv2.remap(img, u - f[..., 0], v - f[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out / np.float32(n)
