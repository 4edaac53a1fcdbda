"""RobotCar test ground-truth depth: read a released set, or build it from ``lms_front`` (docs/reference/datasets.md
§1.4).

**Stored format** (all GT written by the extractor, whatever its source): a 16-bit PNG per test frame
(:mod:`pipeline.data.depth_png`),
``value = round(depth_m * 256)``, ``0`` = no depth, at the full **undistorted 1280x960** resolution (the
ADDS convention, docs/reference/datasets.md §1.4; protocols crop at evaluation time, §1.7). One step is 1/256 m = 3.9 mm
(a rounding error of at most 2 mm, 0.1 % at 2 m and less beyond), and the largest depth is 65535/256 =
255.996 m; depths that do not fit are stored as 0 (LMS-151 range is 50 m, docs/reference/raw_formats.md §A7, so only a
released set could hold such values).

**Building it** (fixes SDK defects 1-3 of docs/reference/raw_formats.md §A9; the rule of w2kun/RNW#2 / md4all):

1. scans: every line of ``lms_front.timestamps`` with ``t - window <= s <= t + window`` (inclusive, the
   SDK's rule), ``window = gt_window_s`` (±4 s as RNW/md4all). Scans whose ``.bin`` was not downloaded
   are skipped and counted (docs/reference/raw_formats.md §A2).
2. each scan k is moved with the vehicle pose **at its own time** s_k, interpolated by
   :func:`pipeline.data.robotcar.raw.interpolate_poses` (true SLERP, no zero-order hold, no off-by-one).
   Pose times must bracket every scan used and the frame time itself, else ``DataError``.
   Vehicle poses: INS: ``T_ned_vehicle = T_ned_ins @ inv(G_vehicle_ins)`` (``gps/ins.csv`` is the INS
   frame, ``extrinsics/ins.txt`` is ``G_vehicle_ins``, docs/reference/raw_formats.md §A6/A8); VO: ``chain_vo`` is
   already the vehicle (= stereo) frame.
3. laser point -> image frame at t: ``inv(T_w_vehicle(t) @ G_camera_image) @ T_w_vehicle(s_k) @
   G_vehicle_laser @ [x, y, 0, 1]`` (LMS points lie in the laser's x-y plane, docs/reference/raw_formats.md §A7;
   stereo = vehicle frame, ``G_camera_image`` from the model file, docs/reference/raw_formats.md §A5).
4. project with the model's K into the undistorted image; depth = z. Keep ``z > GT_MIN_DEPTH_M``
   (0.1 m: nothing real is closer to the lens, and it keeps 1/z finite; the SDK keeps z >= 0) and round
   (u, v) to the **nearest pixel centre** (``floor(u + 0.5)``, centres at integers) inside the image.
5. z-buffer: the **nearest** depth per pixel wins (deterministic: ties cannot change the value).

Known, not fixed (docs/reference/datasets.md §1.4, §4): accumulating ±4 s of a push-broom laser lets points that are
occluded at time t show through where no nearer point lands in the same pixel, and moving objects smear.

Released GT: ADDS 16-bit PNG (/256, named ``<index>.png`` by the ADDS frame name, or ``<timestamp>.png``)
or RNW/STEPS float ``.npy`` (``<ts>_depth.npy`` or ``<ts>.npy``, 0 = invalid); both must be 1280x960.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.data.depth_png import decode_depth_png
from pipeline.data.errors import DataError
from pipeline.data.robotcar import raw
from pipeline.data.robotcar.intrinsics import UNDISTORTED_HEIGHT, UNDISTORTED_WIDTH
from pipeline.geometry.transforms import se3_inverse

#: Points at or closer than this (m, camera z) are dropped (module docstring, step 4).
GT_MIN_DEPTH_M = 0.1
#: Rounding to the nearest pixel centre (centres at integers): index = floor(u + 0.5).
NEAREST_CENTRE_OFFSET = 0.5
MICROSECONDS = 1_000_000


# ---------------------------------------------------------------------------------------------------------
# Released ground truth
# ---------------------------------------------------------------------------------------------------------


def released_gt_candidates(folder: Path, fmt: str, timestamp: int, adds_index: str | None) -> list[Path]:
    """File names tried for one frame, in order (module docstring)."""
    if fmt == "adds_png":
        names = ([f"{adds_index}.png"] if adds_index else []) + [f"{timestamp}.png"]
    elif fmt == "npy":
        names = [f"{timestamp}_depth.npy", f"{timestamp}.npy"]
    else:
        raise ValueError(f"unknown released GT format {fmt!r}")
    return [folder / n for n in names]


def find_released_gt(folder: Path, fmt: str, timestamp: int, adds_index: str | None) -> Path:
    cands = released_gt_candidates(folder, fmt, timestamp, adds_index)
    for c in cands:
        if c.is_file():
            return c
    raise DataError(f"{cands[0]}: expected the released GT of frame {timestamp} ({' or '.join(c.name for c in cands)})")


def read_released_gt(path: Path, fmt: str) -> np.ndarray:
    """Released GT -> float32 ``(960, 1280)`` metres, 0 = invalid. Wrong size or content -> DataError."""
    if fmt == "adds_png":
        depth = decode_depth_png(path)
    else:
        try:
            depth = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise DataError(f"{path}: expected a float .npy depth map, got an unreadable file ({exc})") from None
        if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
            raise DataError(f"{path}: expected a 2-D float depth map, got dtype {depth.dtype} shape {depth.shape}")
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    if depth.shape != (UNDISTORTED_HEIGHT, UNDISTORTED_WIDTH):
        raise DataError(
            f"{path}: expected GT of the undistorted {UNDISTORTED_WIDTH}x{UNDISTORTED_HEIGHT} image, "
            f"got {depth.shape[1]}x{depth.shape[0]}"
        )
    return depth


# ---------------------------------------------------------------------------------------------------------
# Building ground truth from lms_front
# ---------------------------------------------------------------------------------------------------------


def vehicle_poses_from_ins(ins_poses: np.ndarray, g_vehicle_ins: np.ndarray) -> np.ndarray:
    """``T_ned_vehicle = T_ned_ins @ inv(G_vehicle_ins)`` for a stack of INS poses (docs/reference/raw_formats.md §A6,
    A8)."""
    return np.asarray(ins_poses, dtype=np.float64) @ se3_inverse(g_vehicle_ins)


def window_indices(scan_times: np.ndarray, t: int, window_us: int) -> np.ndarray:
    """Indices of the (sorted) scan times within ``[t - window_us, t + window_us]`` (inclusive)."""
    s = np.asarray(scan_times, dtype=np.int64)
    lo = np.searchsorted(s, t - window_us, side="left")
    hi = np.searchsorted(s, t + window_us, side="right")
    return np.arange(lo, hi)


def laser_to_image_transforms(
    pose_times: np.ndarray,
    vehicle_poses: np.ndarray,
    scan_times: np.ndarray,
    t: int,
    g_vehicle_laser: np.ndarray,
    g_camera_image: np.ndarray,
    pose_file: Path,
) -> np.ndarray:
    """``(K, 4, 4)`` maps from the laser frame at each scan time into the image frame at time ``t``.

    Every scan uses the pose interpolated at its own time (module docstring, steps 2-3). Raises
    ``DataError`` naming ``pose_file`` if the pose times do not bracket the scans and ``t``.
    """
    pt = np.asarray(pose_times, dtype=np.int64)
    st = np.asarray(scan_times, dtype=np.int64)
    need_lo = int(min(t, st.min())) if st.size else t
    need_hi = int(max(t, st.max())) if st.size else t
    if need_lo < pt[0] or need_hi > pt[-1]:
        raise DataError(
            f"{pose_file}: expected poses bracketing [{need_lo}, {need_hi}] (the GT window of frame {t}), "
            f"got poses covering [{int(pt[0])}, {int(pt[-1])}]"
        )
    query = np.concatenate([[t], st])
    poses = raw.interpolate_poses(pt, vehicle_poses, query)
    t_image_world = se3_inverse(poses[0] @ g_camera_image)
    return t_image_world @ poses[1:] @ g_vehicle_laser


def laser_points_to_image(scan_xy: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``(N, >=2)`` laser ``x, y`` (z = 0) -> ``(N, 3)`` image-frame points under the 4x4 ``m``.

    Written as explicit element-wise products (no BLAS), so the result is bit-identical in any process.
    """
    x = scan_xy[:, 0]
    y = scan_xy[:, 1]
    out = np.empty((len(x), 3))
    for r in range(3):
        out[:, r] = m[r, 0] * x + m[r, 1] * y + m[r, 3]
    return out


def rasterise_depth(
    points: np.ndarray, k: np.ndarray, width: int, height: int, min_depth: float = GT_MIN_DEPTH_M
) -> np.ndarray:
    """Image-frame points -> float64 ``(height, width)`` z-buffer depth (nearest wins, 0 = empty)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[p[:, 2] > min_depth]
    z = p[:, 2]
    u = np.floor(k[0, 0] * p[:, 0] / z + k[0, 2] + NEAREST_CENTRE_OFFSET)
    v = np.floor(k[1, 1] * p[:, 1] / z + k[1, 2] + NEAREST_CENTRE_OFFSET)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    flat = v[inside].astype(np.int64) * width + u[inside].astype(np.int64)
    z = z[inside]
    depth = np.zeros(height * width)
    if flat.size:
        order = np.lexsort((z, flat))  # by pixel, then by depth: the first of each pixel is the nearest
        flat, z = flat[order], z[order]
        first = np.ones(flat.size, dtype=bool)
        first[1:] = flat[1:] != flat[:-1]
        depth[flat[first]] = z[first]
    return depth.reshape(height, width)


def accumulate_depth(
    scan_paths: list[Path],
    transforms: np.ndarray,
    k: np.ndarray,
    skip_corrupt: bool = False,
    width: int = UNDISTORTED_WIDTH,
    height: int = UNDISTORTED_HEIGHT,
) -> tuple[np.ndarray, int, list[tuple[str, str]]]:
    """Read the scans, move each with its transform, z-buffer: ``(depth, n_points, skipped)``.

    A truncated scan raises :class:`~pipeline.data.robotcar.raw.RobotCarFormatError` unless
    ``skip_corrupt``, which leaves it out and lists ``(path, message)`` in ``skipped``.
    """
    chunks, skipped = [], []
    for path, m in zip(scan_paths, transforms):
        try:
            scan = raw.read_lms_scan(path)
        except raw.RobotCarFormatError as exc:
            if not skip_corrupt:
                raise
            skipped.append((str(path), str(exc)))
            continue
        chunks.append(laser_points_to_image(scan, m))
    pts = np.concatenate(chunks) if chunks else np.zeros((0, 3))
    return rasterise_depth(pts, k, width, height), len(pts), skipped
