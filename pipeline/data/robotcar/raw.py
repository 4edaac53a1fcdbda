"""Strict readers for the raw on-disk formats of the Oxford RobotCar dataset.

The authority for every convention here is ``docs/reference/raw_formats.md`` Part A (sections cited as
"§A<n>"); no code is taken from the RobotCar SDK. Everything is a pure function of its inputs.

Errors: a file that exists but does not have the documented format raises :class:`RobotCarFormatError`
(a ``ValueError``) with a one-line message ``"<path>: expected ..., got ..."``. A file that does not exist
raises ``FileNotFoundError`` instead, because a missing file is normal for RobotCar (chunks that were not
downloaded, docs/reference/raw_formats.md §A2) while a malformed one is not.

Frames (docs/reference/raw_formats.md §A6): the vehicle frame is the stereo camera frame, x forward, y right, z down. A
pose ``T`` is a 4x4 ``[R t; 0 1]`` with ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.data.errors import DataError, truncated_image
from pipeline.geometry.rotations import matrices_to_quats_wxyz, quats_wxyz_to_matrices, slerp
from pipeline.geometry.transforms import se3_from_xyzrpy

PathLike = str | os.PathLike

# ---------------------------------------------------------------------------------------------------------
# Format constants (docs/reference/raw_formats.md §A2, A5, A7, A8)
# ---------------------------------------------------------------------------------------------------------

#: One timestamps line: "<timestamp_us> <chunk>", two non-negative integers and exactly one space (A2).
_TIMESTAMP_LINE = re.compile(r"^(\d+) (\d+)$")
#: Chunks count download tars and start at 1 (A2).
MIN_CHUNK = 1

#: The intrinsics file has exactly this many lines: "fx fy cx cy" then 4 rows of G_camera_image (A5).
CAMERA_MODEL_LINES = 5
#: Numbers per line of the intrinsics file (4 intrinsics, or one 4-wide matrix row).
CAMERA_MODEL_VALUES_PER_LINE = 4
#: Tolerance for G_camera_image being a rigid transform (the SDK files print it with 6 decimals).
RIGID_TOLERANCE = 1e-5

#: Distortion LUT: little-endian float64, 2 values (u then v halves) per undistorted pixel (A5).
LUT_DTYPE = np.dtype("<f8")
LUT_VALUES_PER_PIXEL = 2

#: Extrinsics file: one line of 6 numbers "x y z roll pitch yaw", single spaces (A6).
EXTRINSICS_VALUES = 6

#: LMS-151 scan binaries: float64 little-endian, interleaved (x, y, reflectance) per point (A7).
LMS_DTYPE = np.dtype("<f8")
LMS_VALUES_PER_POINT = 3
LMS_BYTES_PER_POINT = LMS_VALUES_PER_POINT * LMS_DTYPE.itemsize  # 24

#: gps/ins.csv header (A8): 15 columns, northing/easting/down at 5-7, roll/pitch/yaw last.
INS_HEADER = (
    "timestamp",
    "ins_status",
    "latitude",
    "longitude",
    "altitude",
    "northing",
    "easting",
    "down",
    "utm_zone",
    "velocity_north",
    "velocity_east",
    "velocity_down",
    "roll",
    "pitch",
    "yaw",
)
_INS_TEXT_COLUMNS = ("ins_status", "utm_zone")
_INS_FLOAT_COLUMNS = tuple(c for c in INS_HEADER[1:] if c not in _INS_TEXT_COLUMNS)

#: vo/vo.csv header (A8).
VO_HEADER = ("source_timestamp", "destination_timestamp", "x", "y", "z", "roll", "pitch", "yaw")
_VO_FLOAT_COLUMNS = VO_HEADER[2:]

#: The Bayer pattern of the stereo (Bumblebee XB3) raw frames is GBRG: row 0 = G B G B ..., row 1 =
#: R G R G ... (A4). OpenCV names a pattern by the 2nd and 3rd pixel of its 2nd row (here G, R), so the
#: matching code is COLOR_BayerGR2RGB; verified by a mosaic -> demosaic round trip in the tests.
GBRG_TO_RGB = cv2.COLOR_BayerGR2RGB


class RobotCarFormatError(DataError):
    """A RobotCar file exists but does not have the format documented in docs/reference/raw_formats.md Part A."""


# ---------------------------------------------------------------------------------------------------------
# Result types
# ---------------------------------------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A RobotCar camera model (docs/reference/raw_formats.md §A5).

    ``fx, fy, cx, cy`` are pinhole intrinsics (pixels) of the **undistorted** image. ``G_camera_image``
    maps image-frame points (x right, y down, z optical axis) into the camera base frame (x forward,
    y right, z down). ``lut_path`` is where the model's distortion LUT would be; it is not checked here.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    G_camera_image: np.ndarray
    lut_path: Path

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix of the undistorted image."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class PoseSeries:
    """Absolute poses ``poses[k]`` (4x4) at ``timestamps[k]`` (int64 UNIX microseconds), ascending."""

    timestamps: np.ndarray
    poses: np.ndarray


@dataclass(frozen=True, eq=False)
class InsRecord:
    """Contents of ``gps/ins.csv`` (docs/reference/raw_formats.md §A8).

    ``poses[k] = T(northing, easting, down, roll, pitch, yaw)``: the INS frame in the local NED frame.
    ``velocities_ned`` is ``(N, 3)`` (north, east, down) m/s; ``status`` holds the ``ins_status`` strings.
    """

    timestamps: np.ndarray
    poses: np.ndarray
    velocities_ned: np.ndarray
    status: np.ndarray
    latitude_longitude_altitude: np.ndarray
    utm_zone: np.ndarray

    def as_pose_series(self) -> PoseSeries:
        return PoseSeries(self.timestamps, self.poses)


@dataclass(frozen=True, eq=False)
class VoRecord:
    """Rows of ``vo/vo.csv`` (docs/reference/raw_formats.md §A8): ``relative[k]`` is the pose of the frame at
    ``source_timestamps[k]`` expressed in the frame at ``destination_timestamps[k]``."""

    source_timestamps: np.ndarray
    destination_timestamps: np.ndarray
    relative: np.ndarray


# ---------------------------------------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------------------------------------


def _require_file(path: PathLike) -> Path:
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such file")
    return p


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="ascii")
    except UnicodeDecodeError as exc:
        raise RobotCarFormatError(f"{path}: expected ASCII text, got a non-ASCII byte at {exc.start}") from None


def _parse_floats(tokens: list[str], path: Path, where: str) -> list[float]:
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise RobotCarFormatError(f"{path}: expected numbers on {where}, got {' '.join(tokens)!r}") from None
    if not all(np.isfinite(values)):
        raise RobotCarFormatError(f"{path}: expected finite numbers on {where}, got {' '.join(tokens)!r}")
    return values


def se3_stack_from_xyzrpy(xyzrpy: np.ndarray) -> np.ndarray:
    """Vectorised :func:`pipeline.geometry.transforms.se3_from_xyzrpy`: ``(N, 6)`` -> ``(N, 4, 4)``.

    Rows are ``x y z roll pitch yaw`` and ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (docs/reference/raw_formats.md §A6).
    """
    v = np.asarray(xyzrpy, dtype=np.float64).reshape(-1, 6)
    cr, sr = np.cos(v[:, 3]), np.sin(v[:, 3])
    cp, sp = np.cos(v[:, 4]), np.sin(v[:, 4])
    cy, sy = np.cos(v[:, 5]), np.sin(v[:, 5])
    out = np.zeros((v.shape[0], 4, 4))
    out[:, 0, 0] = cy * cp
    out[:, 0, 1] = cy * sp * sr - sy * cr
    out[:, 0, 2] = cy * sp * cr + sy * sr
    out[:, 1, 0] = sy * cp
    out[:, 1, 1] = sy * sp * sr + cy * cr
    out[:, 1, 2] = sy * sp * cr - cy * sr
    out[:, 2, 0] = -sp
    out[:, 2, 1] = cp * sr
    out[:, 2, 2] = cp * cr
    out[:, :3, 3] = v[:, :3]
    out[:, 3, 3] = 1.0
    return out


def _check_strictly_ascending(t: np.ndarray, path: PathLike, what: str, first_data_line: int) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise RobotCarFormatError(
            f"{path}: expected strictly ascending {what}, got {int(t[k])} after {int(t[k - 1])} "
            f"on line {k + first_data_line}"
        )


# ---------------------------------------------------------------------------------------------------------
# Timestamps (docs/reference/raw_formats.md §A2)
# ---------------------------------------------------------------------------------------------------------


def read_timestamps(path: PathLike) -> np.ndarray:
    """Read a ``*.timestamps`` file into an ``(N, 2)`` int64 array of ``(timestamp_us, chunk)``.

    docs/reference/raw_formats.md §A2: one line per frame, ``"<timestamp> <chunk>"`` with exactly one space, no header,
    UNIX microseconds, chunk >= 1, timestamps strictly ascending (they name the files, so no repeats).
    A final newline is optional; blank lines are rejected.
    """
    p = _require_file(path)
    lines = _read_text(p).split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # the terminating newline of the last line
    if not lines:
        raise RobotCarFormatError(f"{p}: expected '<timestamp_us> <chunk>' lines, got an empty file")
    out = np.empty((len(lines), 2), dtype=np.int64)
    for i, line in enumerate(lines):
        m = _TIMESTAMP_LINE.match(line)
        if m is None:
            raise RobotCarFormatError(
                f"{p}: expected '<timestamp_us> <chunk>' (two integers, one space) on line {i + 1}, " f"got {line!r}"
            )
        out[i] = int(m.group(1)), int(m.group(2))
    low = np.flatnonzero(out[:, 1] < MIN_CHUNK)
    if low.size:
        raise RobotCarFormatError(f"{p}: expected chunk >= {MIN_CHUNK} on line {low[0] + 1}, got {out[low[0], 1]}")
    _check_strictly_ascending(out[:, 0], p, "timestamps", first_data_line=1)
    return out


# ---------------------------------------------------------------------------------------------------------
# Camera model and distortion LUT (docs/reference/raw_formats.md §A5)
# ---------------------------------------------------------------------------------------------------------


def read_camera_model(models_dir: PathLike, name: str = "stereo_wide_left") -> CameraModel:
    """Parse ``<models_dir>/<name>.txt`` (docs/reference/raw_formats.md §A5).

    Line 1: ``fx fy cx cy``; lines 2-5: the rows of the 4x4 ``G_camera_image``. Exactly 5 lines (a final
    newline is allowed, a blank line is not, since the SDK's parser would turn it into a ragged matrix).
    ``G_camera_image`` must be rigid (orthonormal rotation with det +1, last row ``0 0 0 1``).
    ``lut_path`` is ``<models_dir>/<name>_distortion_lut.bin``.
    """
    p = _require_file(Path(models_dir) / f"{name}.txt")
    lines = _read_text(p).split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    if len(lines) != CAMERA_MODEL_LINES:
        raise RobotCarFormatError(f"{p}: expected exactly {CAMERA_MODEL_LINES} lines, got {len(lines)}")
    rows = []
    for i, line in enumerate(lines):
        tokens = line.split()
        if len(tokens) != CAMERA_MODEL_VALUES_PER_LINE:
            raise RobotCarFormatError(
                f"{p}: expected {CAMERA_MODEL_VALUES_PER_LINE} numbers on line {i + 1}, got {line!r}"
            )
        rows.append(_parse_floats(tokens, p, f"line {i + 1}"))
    fx, fy, cx, cy = rows[0]
    if fx <= 0 or fy <= 0:
        raise RobotCarFormatError(f"{p}: expected positive focal lengths on line 1, got fx={fx} fy={fy}")
    g = np.array(rows[1:], dtype=np.float64)
    rot = g[:3, :3]
    rigid = (
        np.allclose(g[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE)
        and np.allclose(rot @ rot.T, np.eye(3), atol=RIGID_TOLERANCE)
        and np.linalg.det(rot) > 0
    )
    if not rigid:
        raise RobotCarFormatError(f"{p}: expected a rigid 4x4 G_camera_image on lines 2-5, got {g.tolist()}")
    return CameraModel(
        fx=fx,
        fy=fy,
        cx=cx,
        cy=cy,
        G_camera_image=_frozen(g),
        lut_path=Path(models_dir) / f"{name}_distortion_lut.bin",
    )


def read_distortion_lut(path: PathLike, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``*_distortion_lut.bin`` into ``(map_x, map_y)``, float32 ``(height, width)``, for cv2.remap.

    docs/reference/raw_formats.md §A5: headerless little-endian float64; the first H*W values are u (column), the next
    H*W are v (row); entry k belongs to the **undistorted** pixel (row k // W, col k % W) and holds the
    0-based position to sample in the **distorted** raw image. Raises if the file does not hold exactly
    2*H*W values or holds a non-finite value.
    """
    p = _require_file(path)
    n_values = LUT_VALUES_PER_PIXEL * int(width) * int(height)
    expected_bytes = n_values * LUT_DTYPE.itemsize
    actual_bytes = p.stat().st_size
    if actual_bytes != expected_bytes:
        raise RobotCarFormatError(
            f"{p}: expected {expected_bytes} bytes (2*{height}*{width} float64) for a {width}x{height} LUT, "
            f"got {actual_bytes} bytes"
        )
    values = np.fromfile(p, dtype=LUT_DTYPE)
    if not np.all(np.isfinite(values)):
        raise RobotCarFormatError(f"{p}: expected finite LUT values, got {int(np.sum(~np.isfinite(values)))} NaN/inf")
    half = n_values // LUT_VALUES_PER_PIXEL
    map_x = values[:half].reshape(height, width).astype(np.float32)
    map_y = values[half:].reshape(height, width).astype(np.float32)
    return map_x, map_y


# ---------------------------------------------------------------------------------------------------------
# Images (docs/reference/raw_formats.md §A4)
# ---------------------------------------------------------------------------------------------------------


def demosaic_gbrg(raw: np.ndarray) -> np.ndarray:
    """Demosaic an 8-bit GBRG Bayer mosaic (row 0: G B ..., row 1: R G ...) to uint8 RGB ``(H, W, 3)``.

    docs/reference/raw_formats.md §A4 (stereo pattern ``gbrg``). OpenCV's bilinear demosaic (``COLOR_BayerGR2RGB``, see
    :data:`GBRG_TO_RGB`); the SDK also uses a bilinear demosaic. Output channel order is R, G, B.
    """
    raw = np.asarray(raw)
    if raw.ndim != 2 or raw.dtype != np.uint8:
        raise ValueError(f"expected a 2-D uint8 Bayer mosaic, got dtype {raw.dtype} shape {raw.shape}")
    return cv2.cvtColor(np.ascontiguousarray(raw), GBRG_TO_RGB)


def undistort(img: np.ndarray, map_x: np.ndarray, map_y: np.ndarray) -> np.ndarray:
    """Undistort with a LUT from :func:`read_distortion_lut`: ``out[r, c] = img(map_y[r, c], map_x[r, c])``.

    One ``cv2.remap``, bilinear, samples outside the image are 0 (docs/reference/raw_formats.md §A5). As in the SDK the
    LUT must have the image's size.
    """
    map_x = np.asarray(map_x, dtype=np.float32)
    map_y = np.asarray(map_y, dtype=np.float32)
    if map_x.shape != map_y.shape or map_x.ndim != 2:
        raise ValueError(f"expected two equal 2-D maps, got {map_x.shape} and {map_y.shape}")
    if img.shape[:2] != map_x.shape:
        raise ValueError(f"expected an image of size {map_x.shape} (the LUT's), got {img.shape[:2]}")
    return cv2.remap(img, map_x, map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def load_stereo_image(path: PathLike, map_x: np.ndarray | None, map_y: np.ndarray | None) -> np.ndarray:
    """Load a stereo frame as undistorted uint8 RGB ``(H, W, 3)``: read PNG, demosaic GBRG, undistort.

    docs/reference/raw_formats.md §A4/A5: the PNG must be an 8-bit single-channel raw Bayer mosaic. Pass
    ``map_x = map_y = None`` to skip undistortion (equivalent to an identity LUT).
    """
    p = _require_file(path)
    data = np.fromfile(p, dtype=np.uint8)
    raw = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if raw is None:
        raise RobotCarFormatError(f"{p}: expected a readable PNG, got an undecodable file of {data.size} bytes")
    cut = truncated_image(data)
    if cut:
        raise RobotCarFormatError(f"{p}: expected a complete Bayer PNG, got {cut}")
    if raw.ndim != 2 or raw.dtype != np.uint8:
        raise RobotCarFormatError(
            f"{p}: expected an 8-bit single-channel Bayer PNG, got dtype {raw.dtype} shape {raw.shape}"
        )
    rgb = demosaic_gbrg(raw)
    if map_x is None and map_y is None:
        return rgb
    if map_x is None or map_y is None:
        raise ValueError("expected both map_x and map_y, or neither")
    if rgb.shape[:2] != np.shape(map_x):
        raise RobotCarFormatError(f"{p}: expected an image of size {np.shape(map_x)} (the LUT's), got {rgb.shape[:2]}")
    return undistort(rgb, map_x, map_y)


# ---------------------------------------------------------------------------------------------------------
# Extrinsics (docs/reference/raw_formats.md §A6)
# ---------------------------------------------------------------------------------------------------------


def read_extrinsics(path: PathLike) -> np.ndarray:
    """Read ``extrinsics/<sensor>.txt`` -> 4x4 ``T = [R t; 0 1]``, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    docs/reference/raw_formats.md §A6: one line ``x y z roll pitch yaw`` (metres, radians) with single spaces; the
    trailing newline is optional. For lasers and the INS, ``T = G_vehicle_sensor``; for mono cameras the SDK applies
    the file as ``G_camera_vehicle``. This function only builds the matrix.
    """
    p = _require_file(path)
    text = _read_text(p)
    if text.endswith("\n"):
        text = text[:-1]
    if "\n" in text:
        raise RobotCarFormatError(f"{p}: expected a single line 'x y z roll pitch yaw', got several lines")
    tokens = text.split(" ")
    if len(tokens) != EXTRINSICS_VALUES or any(t == "" for t in tokens):
        raise RobotCarFormatError(f"{p}: expected {EXTRINSICS_VALUES} numbers separated by single spaces, got {text!r}")
    return se3_from_xyzrpy(*_parse_floats(tokens, p, "line 1"))


# ---------------------------------------------------------------------------------------------------------
# Pose files (docs/reference/raw_formats.md §A8)
# ---------------------------------------------------------------------------------------------------------


def _read_csv_table(path: Path, header: tuple[str, ...], text_columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Read a headed CSV into ``{column: (N,) object array of str}``, checking the header and field counts.

    Data line k (0-based) is file line ``k + 2``. Blank lines are rejected (a final newline is fine).
    """
    lines = _read_text(path).splitlines()
    if not lines or tuple(lines[0].split(",")) != header:
        raise RobotCarFormatError(f"{path}: expected header {','.join(header)!r}, got {lines[0] if lines else ''!r}")
    if len(lines) == 1:
        raise RobotCarFormatError(f"{path}: expected at least one data row, got only the header")
    rows = [line.split(",") for line in lines[1:]]
    for k, row in enumerate(rows):
        if len(row) != len(header):
            raise RobotCarFormatError(
                f"{path}: expected {len(header)} comma-separated fields on line {k + 2}, got {len(row)}"
            )
    # Object arrays keep the already-split Python strings (a fixed-width str array would copy them all).
    columns = {}
    for name, values in zip(header, zip(*rows, strict=True), strict=True):
        columns[name] = np.empty(len(values), dtype=object)
        columns[name][:] = values
    for col in text_columns:
        empty = np.flatnonzero(columns[col] == "")
        if empty.size:
            raise RobotCarFormatError(f"{path}: expected a value in column {col!r} on line {empty[0] + 2}, got ''")
    return columns


def _int_column(columns: dict[str, np.ndarray], col: str, path: Path) -> np.ndarray:
    s = columns[col]
    ok = np.array([v.isascii() and v.isdigit() for v in s], dtype=bool)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        raise RobotCarFormatError(f"{path}: expected a non-negative integer {col} on line {k + 2}, got {s[k]!r}")
    return np.array([int(v) for v in s], dtype=np.int64)


def _to_float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")


def _float_columns(columns: dict[str, np.ndarray], cols: tuple[str, ...], path: Path) -> np.ndarray:
    out = np.empty((len(columns[cols[0]]), len(cols)))
    for j, col in enumerate(cols):
        vals = np.array([_to_float(v) for v in columns[col]], dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(vals))
        if bad.size:
            k = int(bad[0])
            raise RobotCarFormatError(
                f"{path}: expected a finite number in column {col!r} on line {k + 2}, got {columns[col][k]!r}"
            )
        out[:, j] = vals
    return out


def read_ins(path: PathLike) -> InsRecord:
    """Read ``gps/ins.csv`` (docs/reference/raw_formats.md §A8) into an :class:`InsRecord`.

    The header must be exactly the 15 columns of :data:`INS_HEADER`. The absolute pose of row k is
    ``T(northing, easting, down, roll, pitch, yaw)`` (the INS frame in local NED; it is **not** the
    vehicle frame, see ``extrinsics/ins.txt``). Timestamps must be strictly ascending. Rows of every
    ``ins_status`` are kept; filter on ``status`` if needed.
    """
    p = _require_file(path)
    table = _read_csv_table(p, INS_HEADER, _INS_TEXT_COLUMNS)
    ts = _int_column(table, "timestamp", p)
    _check_strictly_ascending(ts, p, "timestamps", first_data_line=2)
    f = _float_columns(table, _INS_FLOAT_COLUMNS, p)
    col = {c: f[:, j] for j, c in enumerate(_INS_FLOAT_COLUMNS)}
    xyzrpy = np.stack([col[c] for c in ("northing", "easting", "down", "roll", "pitch", "yaw")], axis=1)
    return InsRecord(
        timestamps=_frozen(ts),
        poses=_frozen(se3_stack_from_xyzrpy(xyzrpy)),
        velocities_ned=_frozen(np.stack([col[c] for c in ("velocity_north", "velocity_east", "velocity_down")], 1)),
        status=_frozen(table["ins_status"].astype(str)),
        latitude_longitude_altitude=_frozen(np.stack([col[c] for c in ("latitude", "longitude", "altitude")], 1)),
        utm_zone=_frozen(table["utm_zone"].astype(str)),
    )


def read_vo(path: PathLike) -> VoRecord:
    """Read ``vo/vo.csv`` (docs/reference/raw_formats.md §A8) into a :class:`VoRecord`.

    Header ``source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw``; row k gives the pose of the
    source frame in the destination frame, ``relative[k] = T(x, y, z, roll, pitch, yaw)``. Source
    timestamps must be strictly ascending (the rows are chained in file order).
    """
    p = _require_file(path)
    table = _read_csv_table(p, VO_HEADER, ())
    src = _int_column(table, "source_timestamp", p)
    dst = _int_column(table, "destination_timestamp", p)
    _check_strictly_ascending(src, p, "source timestamps", first_data_line=2)
    rel = se3_stack_from_xyzrpy(_float_columns(table, _VO_FLOAT_COLUMNS, p))
    return VoRecord(source_timestamps=_frozen(src), destination_timestamps=_frozen(dst), relative=_frozen(rel))


def chain_vo(vo: VoRecord, require_contiguous: bool = False) -> PoseSeries:
    """Absolute poses from relative VO rows, chained the way the SDK does (docs/reference/raw_formats.md §A8).

    ``absolute_k = absolute_{k-1} @ relative_k`` in file order, assigned to ``source_timestamp_k``; the
    chain is anchored with the identity at ``destination_timestamps[0]``. So the result has N+1 poses
    (vehicle frame, relative to the first destination frame) at ``[dest_0, src_0, ..., src_{N-1}]``.
    Like the SDK, later destination timestamps are ignored unless ``require_contiguous`` is set, which
    raises unless every row's destination is the previous row's source.
    """
    src, dst, rel = vo.source_timestamps, vo.destination_timestamps, vo.relative
    if src.shape[0] == 0:
        raise ValueError("expected at least one VO row, got none")
    if dst[0] >= src[0]:
        raise ValueError(f"expected the first VO row's destination before its source, got {dst[0]} >= {src[0]}")
    if require_contiguous:
        gaps = np.flatnonzero(dst[1:] != src[:-1])
        if gaps.size:
            k = int(gaps[0]) + 1
            raise ValueError(
                f"expected VO row {k} to start at the previous source {src[k - 1]}, got destination {dst[k]}"
            )
    poses = np.empty((src.shape[0] + 1, 4, 4))
    poses[0] = np.eye(4)
    for k in range(src.shape[0]):
        poses[k + 1] = poses[k] @ rel[k]
    return PoseSeries(timestamps=_frozen(np.concatenate([dst[:1], src])), poses=_frozen(poses))


# ---------------------------------------------------------------------------------------------------------
# Laser scans (docs/reference/raw_formats.md §A7)
# ---------------------------------------------------------------------------------------------------------


def read_lms_scan(path: PathLike) -> np.ndarray:
    """Read an LMS-151 ``<t>.bin`` -> ``(N, 3)`` float64 ``(x, y, reflectance)`` in the laser frame (z = 0).

    docs/reference/raw_formats.md §A7: headerless float64, interleaved triplets per point. The size must be a positive
    multiple of 24 bytes; anything else is a truncated download.
    """
    p = _require_file(path)
    size = p.stat().st_size
    if size == 0 or size % LMS_BYTES_PER_POINT:
        raise RobotCarFormatError(
            f"{p}: expected a positive multiple of {LMS_BYTES_PER_POINT} bytes (float64 x, y, reflectance "
            f"per point), got {size} bytes"
        )
    return np.fromfile(p, dtype=LMS_DTYPE).astype(np.float64).reshape(-1, LMS_VALUES_PER_POINT)


# ---------------------------------------------------------------------------------------------------------
# Pose interpolation (fixes SDK defects 1 and 3, docs/reference/raw_formats.md §A9)
# ---------------------------------------------------------------------------------------------------------


def interpolate_poses(pose_times: np.ndarray, poses: np.ndarray, query_times: np.ndarray) -> np.ndarray:
    """Interpolate 4x4 poses at ``query_times``: linear translation + quaternion SLERP of the rotation.

    Between the bracketing knots ``t_i <= q <= t_{i+1}`` the fraction is ``(q - t_i) / (t_{i+1} - t_i)``
    (true division, unlike SDK defect 1 in docs/reference/raw_formats.md §A9). A query outside ``[t_0, t_{N-1}]`` raises
    ``ValueError`` instead of wrapping or holding (SDK defect 3). A query equal to a knot returns that
    knot's pose exactly. ``pose_times`` must be strictly ascending; times may be int64 microseconds.
    Returns ``(M, 4, 4)``.
    """
    t = np.asarray(pose_times)
    q = np.asarray(query_times)
    poses = np.asarray(poses, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"expected a non-empty 1-D array of pose times, got shape {t.shape}")
    if poses.shape != (t.size, 4, 4):
        raise ValueError(f"expected poses of shape ({t.size}, 4, 4), got {poses.shape}")
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"expected strictly ascending pose times, got {t[k]} after {t[k - 1]} at index {k}")
    q = q.reshape(-1)
    outside = np.flatnonzero((q < t[0]) | (q > t[-1]))
    if outside.size:
        raise ValueError(
            f"expected query times within the pose bracket [{t[0]}, {t[-1]}], got {outside.size} outside "
            f"(first: {q[outside[0]]})"
        )
    out = np.empty((q.size, 4, 4))
    if t.size == 1:
        out[:] = poses[0]
        return out
    i = np.clip(np.searchsorted(t, q, side="right") - 1, 0, t.size - 2)
    # Differences first, in the input dtype (exact for int64 microseconds), then true division.
    frac = (q - t[i]).astype(np.float64) / (t[i + 1] - t[i]).astype(np.float64)
    p0, p1 = poses[i], poses[i + 1]
    out[:, :3, 3] = p0[:, :3, 3] + frac[:, None] * (p1[:, :3, 3] - p0[:, :3, 3])
    quat = slerp(matrices_to_quats_wxyz(p0[:, :3, :3]), matrices_to_quats_wxyz(p1[:, :3, :3]), frac)
    out[:, :3, :3] = quats_wxyz_to_matrices(quat)
    out[:, 3, :] = (0.0, 0.0, 0.0, 1.0)
    at_knot = np.flatnonzero(frac == 0.0)
    out[at_knot] = p0[at_knot]
    at_end = np.flatnonzero(frac == 1.0)
    out[at_end] = p1[at_end]
    return out
