"""Writer primitives that lay synthetic data out in the raw Oxford RobotCar formats.

The authority is ``docs/reference/raw_formats.md`` Part A and its writer checklist C1 (sections cited as
"§A<n>" / "C1.<n>"). Every function is pure apart from the file it writes, and the bytes written are a
deterministic function of the arguments: floats are written with ``repr`` (the shortest string that reads back
to the same float64, identical on every IEEE-754 platform), binaries are little-endian, PNGs use a fixed
compression level. Nothing is copied from the RobotCar SDK.

The readers in :mod:`pipeline.data.robotcar.raw` read everything written here back exactly.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.data.robotcar.raw import INS_HEADER, LMS_DTYPE, LUT_DTYPE, MIN_CHUNK, VO_HEADER
from pipeline.geometry.geodesy import utm_to_wgs84
from pipeline.geometry.transforms import se3_inverse, xyzrpy_from_se3

PathLike = str | os.PathLike

# ---------------------------------------------------------------------------------------------------------
# Official constants (docs/reference/raw_formats.md §A4, A5, A6, A7)
# ---------------------------------------------------------------------------------------------------------

#: Stereo (Bumblebee XB3) frame size, pixels (A4).
STEREO_WIDTH = 1280
STEREO_HEIGHT = 960

#: SDK ``models/stereo_wide_left.txt`` intrinsics of the undistorted image, pixels (A5).
STEREO_WIDE_LEFT_NAME = "stereo_wide_left"
STEREO_WIDE_LEFT_FX = 983.044006
STEREO_WIDE_LEFT_FY = 983.044006
STEREO_WIDE_LEFT_CX = 643.646973
STEREO_WIDE_LEFT_CY = 493.378998

#: G_camera_image of the stereo models (A5): image axes (x right, y down, z optical axis) into the camera
#: base frame (x forward, y right, z down): camera_x = image_z, camera_y = image_x, camera_z = image_y.
G_CAMERA_IMAGE_STEREO = np.array(
    [[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)

#: SDK ``extrinsics/*.txt`` as (x, y, z, roll, pitch, yaw), metres and radians; sensor -> vehicle (A6).
EXTRINSICS_STEREO = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
EXTRINSICS_INS = (-1.7132, 0.1181, 1.1948, -0.0125, 0.0400, 0.0050)
EXTRINSICS_LMS_FRONT = (1.7589, 0.2268, 1.0411, -0.0437, -1.4572, 0.0356)
EXTRINSICS_LMS_REAR = (-2.5850, 0.2852, 1.0885, -2.8405, -1.5090, -0.3614)
EXTRINSICS_LDMRS = (1.5349, 0.0090, 1.3777, 0.0205, 0.0767, -0.0299)

#: LMS-151 (A7): 270 degree field of view at 0.5 degree steps -> 541 beams, 50 m range, 50 Hz.
LMS151_FOV_DEG = 270.0
LMS151_STEP_DEG = 0.5
LMS151_NUM_BEAMS = int(round(LMS151_FOV_DEG / LMS151_STEP_DEG)) + 1  # 541
LMS151_MAX_RANGE_M = 50.0
LMS151_RATE_HZ = 50.0

#: PNG compression level for the stereo frames (any fixed value gives deterministic bytes; 3 is fast).
PNG_COMPRESSION_LEVEL = 3

#: ins.csv columns the SDK does not read (A8): the status string, the UTM zone of northing/easting (Oxford
#: lies in zone 30U) and latitude/longitude/altitude, which are the WGS84 coordinates of each row's
#: northing/easting (UTM zone 30, northern hemisphere) and minus its down (NED down from sea level).
INS_STATUS_GOOD = "INS_SOLUTION_GOOD"
OXFORD_UTM_ZONE = "30U"
OXFORD_UTM_ZONE_NUMBER = 30

#: Newton iterations for inverting the radial polynomial, and the residual (normalised units) accepted.
_NEWTON_ITERATIONS = 30
_NEWTON_TOLERANCE = 1e-12
#: Rotation parts of poses given to the writers must be orthonormal to this tolerance.
_ROTATION_TOLERANCE = 1e-6


def _fmt(x: float) -> str:
    """Deterministic float text: the shortest repr that round-trips to the same float64."""
    x = float(x)
    if not np.isfinite(x):
        raise ValueError(f"expected a finite number to write, got {x}")
    return repr(x)


def _write_bytes(path: PathLike, data: bytes) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(data)
    return p


def _check_pose_stack(poses: np.ndarray, n: int, what: str) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (n, 4, 4):
        raise ValueError(f"expected {what} of shape ({n}, 4, 4), got {poses.shape}")
    rot = poses[:, :3, :3]
    err = np.abs(rot @ np.swapaxes(rot, 1, 2) - np.eye(3)).max() if n else 0.0
    if not np.all(np.isfinite(poses)) or err > _ROTATION_TOLERANCE or np.any(np.linalg.det(rot) <= 0):
        raise ValueError(f"expected rigid transforms in {what}, got a non-orthonormal rotation (error {err:.3g})")
    if not np.allclose(poses[:, 3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"expected last rows 0 0 0 1 in {what}")
    return poses


def _check_timestamps(timestamps_us: np.ndarray, what: str = "timestamps") -> np.ndarray:
    t = np.asarray(timestamps_us)
    if t.ndim != 1 or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"expected a 1-D integer array of {what} (microseconds), got {t.dtype} {t.shape}")
    if np.any(t < 0) or np.any(np.diff(t) <= 0):
        raise ValueError(f"expected non-negative, strictly ascending {what}")
    return t.astype(np.int64)


# ---------------------------------------------------------------------------------------------------------
# Lens distortion (docs/reference/raw_formats.md §A5, C1.3-4)
# ---------------------------------------------------------------------------------------------------------


def radial_distortion_lut(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, k1: float, k2: float
) -> tuple[np.ndarray, np.ndarray]:
    """Forward LUT of a two-term radial model: float64 ``(u, v)``, each ``(height, width)``.

    For every **undistorted** pixel (row, col) (integer indices = pixel centres, 0-based, the same frame
    as ``cx, cy``): ``x_u = (col - cx) / fx``, ``y_u = (row - cy) / fy``, ``r^2 = x_u^2 + y_u^2``,
    ``x_d = x_u (1 + k1 r^2 + k2 r^4)`` (same for y), and ``u = fx x_d + cx``, ``v = fy y_d + cy`` is the
    0-based position to sample in the **distorted** raw image (docs/reference/raw_formats.md §A5). Barrel
    distortion: k1 < 0. The raw and undistorted images share the intrinsics.
    """
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    x_u = (cols - cx) / fx
    y_u = (rows - cy) / fy
    r2 = x_u * x_u + y_u * y_u
    factor = 1.0 + k1 * r2 + k2 * r2 * r2
    return fx * x_u * factor + cx, fy * y_u * factor + cy


def write_distortion_lut(path: PathLike, u: np.ndarray, v: np.ndarray) -> Path:
    """Write ``<name>_distortion_lut.bin``: little-endian float64, all H*W u values then all H*W v values,
    row-major over the undistorted pixels (docs/reference/raw_formats.md §A5). ``u = col, v = row`` is the identity
    LUT."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if u.ndim != 2 or u.shape != v.shape:
        raise ValueError(f"expected two equal 2-D arrays u, v, got {u.shape} and {v.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        raise ValueError("expected finite LUT values")
    return _write_bytes(path, np.concatenate([u.ravel(), v.ravel()]).astype(LUT_DTYPE).tobytes())


@dataclass(frozen=True, eq=False)
class InverseDistortionMaps:
    """cv2.remap maps (float32, raw ``height x width``) from the distorted raw image into an undistorted
    canvas of ``(height + 2 margin) x (width + 2 margin)`` (canvas pixel = undistorted pixel + margin)."""

    map_x: np.ndarray
    map_y: np.ndarray
    margin: int

    @property
    def canvas_shape(self) -> tuple[int, int]:
        h, w = self.map_x.shape
        return h + 2 * self.margin, w + 2 * self.margin


def _undistort_radius(r_d: np.ndarray, k1: float, k2: float) -> np.ndarray:
    """Solve ``r_u (1 + k1 r_u^2 + k2 r_u^4) = r_d`` for r_u by Newton iteration from ``r_u = r_d``."""
    r = r_d.copy()
    for _ in range(_NEWTON_ITERATIONS):
        r2 = r * r
        f = r * (1.0 + k1 * r2 + k2 * r2 * r2) - r_d
        df = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2
        if np.any(df <= 0):
            raise ValueError("the radial polynomial is not monotonic over the image (k1, k2 too strong)")
        r = r - f / df
    r2 = r * r
    residual = np.abs(r * (1.0 + k1 * r2 + k2 * r2 * r2) - r_d).max()
    if not np.isfinite(residual) or residual > _NEWTON_TOLERANCE:
        raise ValueError(f"radial inversion did not converge (residual {residual:.3g})")
    return r


def inverse_distortion_maps(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, k1: float, k2: float, margin: int
) -> InverseDistortionMaps:
    """Maps that turn an undistorted render into the distorted raw frame (the inverse of the LUT above).

    For every **distorted** raw pixel (row, col): ``x_d = (col - cx) / fx``, ``y_d = (row - cy) / fy``;
    the undistorted radius r_u solves ``r_u (1 + k1 r_u^2 + k2 r_u^4) = r_d`` (Newton), ``x_u = x_d r_u /
    r_d``; the sample position is ``(fx x_u + cx + margin, fy y_u + cy + margin)`` in the canvas, which is
    the undistorted image enlarged by ``margin`` pixels on every side (barrel distortion makes the raw
    corners see beyond the undistorted frame). Raises ``ValueError`` if the margin is too small for some
    raw pixel to be sampled inside the canvas; :func:`required_margin` gives the smallest valid one.
    """
    margin = int(margin)
    if margin < 0:
        raise ValueError(f"expected margin >= 0, got {margin}")
    map_x, map_y = _inverse_maps_unpadded(width, height, fx, fy, cx, cy, k1, k2)
    need = _margin_needed(map_x, map_y, width, height)
    if need > margin:
        raise ValueError(f"expected margin >= {need} px so every raw pixel samples inside the canvas, got {margin}")
    return InverseDistortionMaps(
        map_x=(map_x + margin).astype(np.float32), map_y=(map_y + margin).astype(np.float32), margin=margin
    )


def _inverse_maps_unpadded(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, k1: float, k2: float
) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    x_d = (cols - cx) / fx
    y_d = (rows - cy) / fy
    r_d = np.hypot(x_d, y_d)
    r_u = _undistort_radius(r_d, k1, k2)
    scale = np.divide(r_u, r_d, out=np.ones_like(r_d), where=r_d > 0)
    return fx * x_d * scale + cx, fy * y_d * scale + cy


def _margin_needed(map_x: np.ndarray, map_y: np.ndarray, width: int, height: int) -> int:
    """Smallest integer margin with every sample position inside [0, size - 1] of the padded canvas."""
    over = max(-map_x.min(), -map_y.min(), map_x.max() - (width - 1), map_y.max() - (height - 1), 0.0)
    return int(np.ceil(over))


def required_margin(width: int, height: int, fx: float, fy: float, cx: float, cy: float, k1: float, k2: float) -> int:
    """Smallest ``margin`` accepted by :func:`inverse_distortion_maps` for this camera."""
    map_x, map_y = _inverse_maps_unpadded(width, height, fx, fy, cx, cy, k1, k2)
    return _margin_needed(map_x, map_y, width, height)


def distort_canvas(canvas_rgb: np.ndarray, maps: InverseDistortionMaps) -> np.ndarray:
    """Resample an undistorted canvas ``(H + 2m) x (W + 2m) x 3`` (uint8 or float32) into the distorted raw
    frame ``H x W x 3`` (same dtype), one bilinear ``cv2.remap``, constant-0 border."""
    canvas_rgb = np.asarray(canvas_rgb)
    if canvas_rgb.dtype not in (np.uint8, np.float32) or canvas_rgb.ndim != 3 or canvas_rgb.shape[2] != 3:
        raise ValueError(f"expected a uint8/float32 HxWx3 canvas, got {canvas_rgb.dtype} {canvas_rgb.shape}")
    if canvas_rgb.shape[:2] != maps.canvas_shape:
        raise ValueError(f"expected a canvas of size {maps.canvas_shape}, got {canvas_rgb.shape[:2]}")
    return cv2.remap(
        canvas_rgb,
        maps.map_x,
        maps.map_y,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )


# ---------------------------------------------------------------------------------------------------------
# Images (docs/reference/raw_formats.md §A4, C1.3)
# ---------------------------------------------------------------------------------------------------------


def mosaic_gbrg(rgb: np.ndarray) -> np.ndarray:
    """Sample an RGB ``(H, W, 3)`` uint8 image with the stereo GBRG Bayer pattern -> ``(H, W)`` uint8.

    docs/reference/raw_formats.md §A4: row 0 = G B G B ..., row 1 = R G R G ... (even rows: G at even columns, B at odd;
    odd rows: R at even columns, G at odd).
    """
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected a uint8 HxWx3 RGB image, got {rgb.dtype} {rgb.shape}")
    out = np.empty(rgb.shape[:2], dtype=np.uint8)
    out[0::2, 0::2] = rgb[0::2, 0::2, 1]
    out[0::2, 1::2] = rgb[0::2, 1::2, 2]
    out[1::2, 0::2] = rgb[1::2, 0::2, 0]
    out[1::2, 1::2] = rgb[1::2, 1::2, 1]
    return out


def write_stereo_png(path: PathLike, mosaic: np.ndarray) -> Path:
    """Write an 8-bit single-channel PNG (the raw Bayer frame, docs/reference/raw_formats.md §A4) with a fixed
    compression level, so the bytes depend only on the pixels (and the bundled libpng/zlib)."""
    mosaic = np.asarray(mosaic)
    if mosaic.dtype != np.uint8 or mosaic.ndim != 2:
        raise ValueError(f"expected a uint8 HxW mosaic, got {mosaic.dtype} {mosaic.shape}")
    ok, buf = cv2.imencode(".png", mosaic, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION_LEVEL])
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    return _write_bytes(path, buf.tobytes())


# ---------------------------------------------------------------------------------------------------------
# Text files (docs/reference/raw_formats.md §A2, A5, A6)
# ---------------------------------------------------------------------------------------------------------


def write_timestamps(path: PathLike, timestamps_us: np.ndarray, chunks: np.ndarray) -> Path:
    """Write a ``*.timestamps`` file: ``"<timestamp_us> <chunk>\\n"`` per frame, one space, no header,
    strictly ascending timestamps, chunks >= 1 and non-decreasing (docs/reference/raw_formats.md §A2, C1.2)."""
    t = _check_timestamps(timestamps_us)
    c = np.asarray(chunks)
    if c.shape != t.shape or not np.issubdtype(c.dtype, np.integer):
        raise ValueError(f"expected one integer chunk per timestamp, got {c.dtype} {c.shape} for {t.shape}")
    if t.size == 0:
        raise ValueError("expected at least one timestamp")
    if np.any(c < MIN_CHUNK) or np.any(np.diff(c) < 0):
        raise ValueError(f"expected chunks >= {MIN_CHUNK} and non-decreasing")
    text = "".join(f"{int(a)} {int(b)}\n" for a, b in zip(t, c, strict=True))
    return _write_bytes(path, text.encode("ascii"))


def write_camera_model(models_dir: PathLike, name: str, fx: float, fy: float, cx: float, cy: float) -> Path:
    """Write ``<models_dir>/<name>.txt``: exactly 5 lines, ``fx fy cx cy`` then the 4 rows of
    :data:`G_CAMERA_IMAGE_STEREO`, single spaces, no newline after the last line (docs/reference/raw_formats.md §A5,
    C1.4)."""
    lines = [" ".join(_fmt(x) for x in (fx, fy, cx, cy))]
    lines += [" ".join(_fmt(x) for x in row) for row in G_CAMERA_IMAGE_STEREO]
    return _write_bytes(Path(models_dir) / f"{name}.txt", "\n".join(lines).encode("ascii"))


def write_extrinsics(path: PathLike, x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> Path:
    """Write ``extrinsics/<sensor>.txt``: one line ``x y z roll pitch yaw`` with single spaces and a final
    newline (metres, radians; sensor -> vehicle for lasers and INS, docs/reference/raw_formats.md §A6, C1.5)."""
    return _write_bytes(path, (" ".join(_fmt(a) for a in (x, y, z, roll, pitch, yaw)) + "\n").encode("ascii"))


# ---------------------------------------------------------------------------------------------------------
# Laser scans (docs/reference/raw_formats.md §A7, C1.6)
# ---------------------------------------------------------------------------------------------------------


def lms151_beam_directions() -> np.ndarray:
    """Unit beam directions ``(541, 3)`` of an LMS-151 in its own frame.

    The beams lie in the laser x-y plane (z = 0), beam k at angle ``-135 + 0.5 k`` degrees from the laser
    x axis towards +y, so beam 270 points along +x. docs/reference/raw_formats.md §A7 gives the 270 degree field of view
    and 0.5 degree resolution; the beam order and zero direction are a design choice (INF).
    """
    angles = np.deg2rad(-LMS151_FOV_DEG / 2.0 + LMS151_STEP_DEG * np.arange(LMS151_NUM_BEAMS))
    return np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)


def write_lms_scan(path: PathLike, points_xyR: np.ndarray) -> Path:
    """Write an LMS ``<t>.bin``: little-endian float64, interleaved ``(x, y, reflectance)`` per point in
    the scan plane of the laser frame (docs/reference/raw_formats.md §A7, C1.6). At least one point (the reader rejects
    empty files as truncated)."""
    pts = np.asarray(points_xyR, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
        raise ValueError(f"expected a non-empty (N, 3) array of x, y, reflectance, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("expected finite scan values")
    return _write_bytes(path, np.ascontiguousarray(pts).astype(LMS_DTYPE).tobytes())


# ---------------------------------------------------------------------------------------------------------
# Pose files (docs/reference/raw_formats.md §A8, C1.7)
# ---------------------------------------------------------------------------------------------------------


def write_ins(path: PathLike, timestamps: np.ndarray, T_ned_ins: np.ndarray, velocities: np.ndarray) -> Path:
    """Write ``gps/ins.csv`` with the 15-column header of docs/reference/raw_formats.md §A8.

    Row k: ``timestamp, INS_SOLUTION_GOOD, latitude, longitude, altitude, northing, easting, down, 30U,
    velocity_north, velocity_east, velocity_down, roll, pitch, yaw`` where northing/easting/down and
    roll/pitch/yaw are those of ``T_ned_ins[k]`` (the INS frame in local NED, R = Rz Ry Rx) and
    ``velocities[k]`` is (north, east, down) m/s. Latitude/longitude are the WGS84 coordinates of
    northing/easting in UTM zone 30N, altitude is ``-down`` (informational: the SDK does not read them).
    """
    t = _check_timestamps(timestamps)
    poses = _check_pose_stack(T_ned_ins, t.size, "T_ned_ins")
    vel = np.asarray(velocities, dtype=np.float64)
    if vel.shape != (t.size, 3):
        raise ValueError(f"expected velocities of shape ({t.size}, 3), got {vel.shape}")
    latitude, longitude = utm_to_wgs84(poses[:, 0, 3], poses[:, 1, 3], OXFORD_UTM_ZONE_NUMBER)
    lines = [",".join(INS_HEADER)]
    for k in range(t.size):
        n, e, d, roll, pitch, yaw = xyzrpy_from_se3(poses[k])
        fields = [
            str(int(t[k])),
            INS_STATUS_GOOD,
            _fmt(latitude[k]),
            _fmt(longitude[k]),
            _fmt(-d),
            _fmt(n),
            _fmt(e),
            _fmt(d),
            OXFORD_UTM_ZONE,
            *(_fmt(x) for x in vel[k]),
            _fmt(roll),
            _fmt(pitch),
            _fmt(yaw),
        ]
        lines.append(",".join(fields))
    return _write_bytes(path, ("\n".join(lines) + "\n").encode("ascii"))


def write_vo(path: PathLike, timestamps: np.ndarray, T_world_vehicle: np.ndarray) -> Path:
    """Write ``vo/vo.csv`` (docs/reference/raw_formats.md §A8, C1.7) from absolute vehicle poses at consecutive stereo
    frames.

    One row per consecutive pair (k-1, k), k = 1..N-1: ``source_timestamp = timestamps[k]`` (newer),
    ``destination_timestamp = timestamps[k-1]``, and ``x y z roll pitch yaw`` of
    ``inv(T[k-1]) @ T[k]`` (the source frame in the destination frame). Chaining the rows as the SDK does
    gives back ``inv(T[0]) @ T[k]``.
    """
    t = _check_timestamps(timestamps)
    if t.size < 2:
        raise ValueError(f"expected at least 2 poses for VO, got {t.size}")
    poses = _check_pose_stack(T_world_vehicle, t.size, "T_world_vehicle")
    lines = [",".join(VO_HEADER)]
    for k in range(1, t.size):
        rel = se3_inverse(poses[k - 1]) @ poses[k]
        lines.append(",".join([str(int(t[k])), str(int(t[k - 1]))] + [_fmt(x) for x in xyzrpy_from_se3(rel)]))
    return _write_bytes(path, ("\n".join(lines) + "\n").encode("ascii"))
