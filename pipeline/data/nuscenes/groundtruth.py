"""Sparse LiDAR ground-truth depth of nuScenes keyframes (docs/reference/datasets.md §2.3; docs/reference/raw_formats.md
§B4, B5).

Projection: the **official** devkit ``NuScenesExplorer.map_pointcloud_to_image`` (docs/reference/raw_formats.md §B5):
the LIDAR_TOP keyframe of a sample goes lidar -> ego(t_lidar) -> global -> ego(t_cam) -> CAM_FRONT, depth =
camera z, points with z <= ``min_dist`` (1 m) and those outside the 1-pixel border are dropped. To keep
worker processes light it runs on :class:`RecordTables`, a stand-in for the ``NuScenes`` object that
holds only the six records the function reads (two sample_data, two calibrated_sensor, two ego_pose),
so no worker has to load the whole database (minutes and gigabytes on v1.0-trainval).

Rasterisation at the full 1600x900 (no resize, docs/reference/datasets.md §2.3): the devkit returns ``(u, v)`` with
integer values at pixel centres, so the pixel that contains a point is ``(rint(u), rint(v))``. Where
several points fall into one pixel we keep the **nearest** (smallest depth), a z-buffer. md4all instead
truncates ``(u, v)`` to int and lets the last point written win (``generate_image_from_points``); we do
not copy that: truncation shifts every point by up to one pixel to the upper left, and last-write-wins
lets a background point behind an occluding edge overwrite the foreground.

File format (``gt/<scene>/<token>.npz``, ``np.savez_compressed``, no pickle), one point per pixel,
sorted by ``(v, u)``:

=======  ==============  ==================================================
u, v     uint16 (N,)     pixel column / row at the full camera resolution
depth    float32 (N,)    camera z in metres (> min_dist)
width    int32 scalar    image width the pixels refer to (1600)
height   int32 scalar    image height (900)
=======  ==============  ==================================================
"""

from __future__ import annotations

import io
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.data.errors import DataError

#: LIDAR_TOP ``.pcd.bin``: headerless little-endian float32, 5 values per point (docs/reference/raw_formats.md §B4).
LIDAR_VALUES_PER_POINT = 5
LIDAR_POINT_BYTES = LIDAR_VALUES_PER_POINT * 4  # 20
#: Keys of a sparse GT file (module docstring).
SPARSE_KEYS = ("u", "v", "depth", "width", "height")
#: The tables ``map_pointcloud_to_image`` reads (docs/reference/raw_formats.md §B5).
PROJECTION_TABLES = ("sample_data", "calibrated_sensor", "ego_pose")
#: sample_data fields it reads (``sensor_modality`` is derived by the devkit at load,
#: docs/reference/raw_formats.md §B2).
SAMPLE_DATA_FIELDS = ("filename", "calibrated_sensor_token", "ego_pose_token", "sensor_modality", "is_key_frame")


@dataclass(frozen=True)
class SparseDepth:
    """One sparse GT depth map (see the module docstring)."""

    u: np.ndarray
    v: np.ndarray
    depth: np.ndarray
    width: int
    height: int

    def dense(self) -> np.ndarray:
        """Dense float32 ``(height, width)``; 0 where there is no LiDAR point."""
        out = np.zeros((self.height, self.width), dtype=np.float32)
        out[self.v.astype(np.int64), self.u.astype(np.int64)] = self.depth
        return out


class RecordTables:
    """The part of a ``NuScenes`` object that ``NuScenesExplorer.map_pointcloud_to_image`` uses:
    ``dataroot`` and ``get(table, token)`` (docs/reference/raw_formats.md §B5). Picklable, so it travels to worker
    processes."""

    def __init__(self, dataroot: str | os.PathLike, tables: Mapping[str, Mapping[str, dict]]):
        self.dataroot = str(dataroot)
        self.tables = {name: dict(rows) for name, rows in tables.items()}

    def get(self, table: str, token: str) -> dict:
        return self.tables[table][token]


def projection_records(nusc, lidar_token: str, camera_token: str) -> RecordTables:
    """The six records of ``nusc`` that projecting ``lidar_token`` into ``camera_token`` reads."""
    tables: dict[str, dict[str, dict]] = {name: {} for name in PROJECTION_TABLES}
    for token in (lidar_token, camera_token):
        sd = nusc.get("sample_data", token)
        tables["sample_data"][token] = {k: sd[k] for k in SAMPLE_DATA_FIELDS}
        cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
        tables["calibrated_sensor"][cs["token"]] = dict(cs)
        ep = nusc.get("ego_pose", sd["ego_pose_token"])
        tables["ego_pose"][ep["token"]] = dict(ep)
    return RecordTables(nusc.dataroot, tables)


#: a LIDAR_TOP coordinate beyond this is corrupt data, not a return (HDL-32E: ~100 m; docs/reference/raw_formats.md §B4)
LIDAR_PLAUSIBLE_RANGE_M = 1000.0


def check_lidar_file(path: Path) -> None:
    """DataError unless ``path`` is a ``.pcd.bin`` whose size is a whole number of 20-byte points (B4).

    The devkit would ``reshape((-1, 5))`` a truncated file into a ValueError that names no file; NaN, inf
    or absurdly distant coordinates (a bit flip in an exponent) are refused too."""
    if not path.is_file():
        raise DataError(f"{path}: expected a LIDAR_TOP .pcd.bin file, got no file")
    size = path.stat().st_size
    if size == 0 or size % LIDAR_POINT_BYTES:
        raise DataError(
            f"{path}: expected float32 x{LIDAR_VALUES_PER_POINT} points (size a positive multiple of "
            f"{LIDAR_POINT_BYTES} bytes), got {size} bytes"
        )
    xyz = np.fromfile(path, dtype=np.float32).reshape(-1, LIDAR_VALUES_PER_POINT)[:, :3]
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        raise DataError(f"{path}: expected finite point coordinates, got {int(bad.sum())} points with NaN or inf")
    far = float(np.abs(xyz).max()) if len(xyz) else 0.0
    if far > LIDAR_PLAUSIBLE_RANGE_M:
        raise DataError(f"{path}: expected points within {LIDAR_PLAUSIBLE_RANGE_M:g} m of the sensor (an HDL-32E "
                        f"reaches ~100 m), got a coordinate of {far:.4g} m")


def project_lidar(
    records: RecordTables, lidar_token: str, camera_token: str, min_dist: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int]]:
    """``(u, v, depth, (width, height))`` of the LiDAR points seen by the camera, from the devkit's
    ``map_pointcloud_to_image`` (docs/reference/raw_formats.md §B5); ``(width, height)`` is the real image size it
    used."""
    from nuscenes.nuscenes import NuScenesExplorer  # lazy: importing the devkit takes ~1 s

    check_lidar_file(Path(records.dataroot) / records.get("sample_data", lidar_token)["filename"])
    points, depth, image = NuScenesExplorer(records).map_pointcloud_to_image(
        pointsensor_token=lidar_token, camera_token=camera_token, min_dist=min_dist
    )
    size = image.size
    image.close()
    return points[0], points[1], np.asarray(depth), (int(size[0]), int(size[1]))


def rasterise_nearest(
    u: np.ndarray, v: np.ndarray, depth: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One point per pixel ``(rint(u), rint(v))``, the nearest one; sorted by ``(v, u)``.

    Returns ``(u uint16, v uint16, depth float32)``. Points outside the image are dropped (the devkit's
    1-pixel border already keeps them inside)."""
    col = np.rint(np.asarray(u, dtype=np.float64)).astype(np.int64)
    row = np.rint(np.asarray(v, dtype=np.float64)).astype(np.int64)
    z = np.asarray(depth, dtype=np.float64)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height) & np.isfinite(z)
    col, row, z = col[inside], row[inside], z[inside]
    pixel = row * width + col
    order = np.lexsort((z, pixel))  # by pixel, then nearest first
    pixel, z = pixel[order], z[order]
    first = np.ones(pixel.size, dtype=bool)
    first[1:] = pixel[1:] != pixel[:-1]
    pixel, z = pixel[first], z[first]
    return (pixel % width).astype(np.uint16), (pixel // width).astype(np.uint16), z.astype(np.float32)


def encode_sparse_depth(u: np.ndarray, v: np.ndarray, depth: np.ndarray, width: int, height: int) -> bytes:
    """``.npz`` bytes of a sparse GT map (deterministic: zip entries carry a fixed 1980 date)."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        u=np.asarray(u, dtype=np.uint16),
        v=np.asarray(v, dtype=np.uint16),
        depth=np.asarray(depth, dtype=np.float32),
        width=np.int32(width),
        height=np.int32(height),
    )
    return buf.getvalue()


def read_sparse_depth(path: str | os.PathLike) -> SparseDepth:
    """Read a sparse GT file; DataError naming the file if it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise DataError(f"{path}: expected a sparse GT depth .npz, got no file") from None
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise DataError(f"{path}: expected a sparse GT depth .npz, got unreadable data ({e})") from None
    missing = [k for k in SPARSE_KEYS if k not in arrays]
    if missing:
        raise DataError(f"{path}: expected sparse depth arrays {list(SPARSE_KEYS)}, got {sorted(arrays)}")
    sparse = SparseDepth(
        u=arrays["u"], v=arrays["v"], depth=arrays["depth"], width=int(arrays["width"]), height=int(arrays["height"])
    )
    n = sparse.depth.shape
    if sparse.u.shape != n or sparse.v.shape != n or len(n) != 1:
        raise DataError(f"{path}: expected u, v, depth of one length, got {sparse.u.shape}, {sparse.v.shape}, {n}")
    if n[0] and (int(sparse.u.max()) >= sparse.width or int(sparse.v.max()) >= sparse.height):
        raise DataError(f"{path}: expected pixels inside {sparse.width}x{sparse.height}, got some outside")
    return sparse


def load_sparse_depth(path: str | os.PathLike) -> np.ndarray:
    """Dense float32 ``(H, W)`` GT depth (metres, 0 = no point) at the full camera resolution."""
    return read_sparse_depth(path).dense()
