"""What the RobotCar extraction reads from the raw tree: the camera model, vehicle poses and each run's frames.

Layout (docs/reference/raw_formats.md Part A): ``models/`` and ``extrinsics/`` at the root, one folder per run
(traversal) with ``stereo.timestamps``, ``stereo/left/<t>.png``, ``vo/vo.csv``, ``gps/ins.csv``,
``lms_front.timestamps`` and ``lms_front/<t>.bin``. Runs in the main process; a missing or malformed file
raises :class:`~pipeline.data.errors.DataError` naming it.

Poses (``T_world_cam``, camera = the stereo/left **image** frame: x right, y down, z forward): vehicle
poses from the pose source, times ``G_camera_image`` of the model (stereo = vehicle frame,
docs/reference/raw_formats.md §A5/A6). World frame: VO: the vehicle frame of the first ``vo.csv`` destination frame (SDK
chaining, docs/reference/raw_formats.md §A8); INS: local NED axes with the origin moved to the first ``ins.csv``
position (``T_ned_vehicle = T_ned_ins @ inv(G_vehicle_ins)``), which keeps the numbers small. Frames outside the
pose source's time span have no pose (NaN).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.config import ConfigError, RobotCarExtractConfig
from pipeline.data.errors import DataError
from pipeline.data.robotcar import groundtruth as gtm
from pipeline.data.robotcar import raw
from pipeline.data.robotcar.intrinsics import UNDISTORTED_HEIGHT, UNDISTORTED_WIDTH

#: Raw-tree names (docs/reference/raw_formats.md §A1-A8).
CAMERA_MODEL_NAME = "stereo_wide_left"  # the model of stereo/left (docs/reference/raw_formats.md §A5)
IMAGE_DIR = Path("stereo") / "left"
STEREO_TIMESTAMPS = "stereo.timestamps"
LMS_DIR = "lms_front"
LMS_TIMESTAMPS = "lms_front.timestamps"
INS_FILE = Path("gps") / "ins.csv"
VO_FILE = Path("vo") / "vo.csv"
EXTRINSICS_DIR = "extrinsics"
MODELS_DIR = "models"


def require_file(path: Path, what: str) -> Path:
    """``path`` if it is a file, else a DataError saying it should hold ``what``."""
    if not path.is_file():
        raise DataError(f"{path}: expected {what}, got no such file")
    return path


@dataclass(frozen=True, eq=False)
class Camera:
    """The stereo/left camera model, its undistortion LUT (``map_x``, ``map_y``: where each undistorted pixel
    samples the raw image) and the files they were read from."""

    model: raw.CameraModel
    map_x: np.ndarray
    map_y: np.ndarray
    files: tuple[Path, ...]


def load_camera(root: Path) -> Camera:
    """``models/stereo_wide_left.txt`` and its LUT (docs/reference/raw_formats.md §A5); missing or malformed ->
    DataError."""
    models = root / MODELS_DIR
    txt = require_file(models / f"{CAMERA_MODEL_NAME}.txt",
                       f"the {CAMERA_MODEL_NAME} camera model (docs/reference/raw_formats.md §A5)")
    model = raw.read_camera_model(models, CAMERA_MODEL_NAME)
    require_file(model.lut_path, f"the {CAMERA_MODEL_NAME} distortion LUT (docs/reference/raw_formats.md §A5)")
    map_x, map_y = raw.read_distortion_lut(model.lut_path, UNDISTORTED_WIDTH, UNDISTORTED_HEIGHT)
    return Camera(model, map_x, map_y, (txt, model.lut_path))


def read_extrinsics(root: Path, sensor: str) -> np.ndarray:
    """The 4x4 ``extrinsics/<sensor>.txt`` transform (docs/reference/raw_formats.md §A6)."""
    path = require_file(root / EXTRINSICS_DIR / f"{sensor}.txt", f"the {sensor} extrinsics 'x y z roll pitch yaw'")
    return raw.read_extrinsics(path)


@dataclass(frozen=True, eq=False)
class PoseSource:
    """Vehicle poses ``T_world_vehicle`` at ``times``, read from ``path``."""

    times: np.ndarray
    vehicle: np.ndarray
    path: Path


def load_pose_source(root: Path, run_dir: Path, source: str) -> PoseSource:
    """Vehicle poses from ``vo/vo.csv`` (chained, docs/reference/raw_formats.md §A8) or ``gps/ins.csv`` +
    ``extrinsics/ins.txt``."""
    if source == "vo":
        path = require_file(run_dir / VO_FILE, "visual odometry vo/vo.csv (docs/reference/raw_formats.md §A8)")
        try:
            series = raw.chain_vo(raw.read_vo(path))
        except DataError:
            raise
        except ValueError as exc:
            raise DataError(f"{path}: {exc}") from None
        return PoseSource(series.timestamps, series.poses, path)
    if source == "ins":
        path = require_file(run_dir / INS_FILE, "the INS solution gps/ins.csv (docs/reference/raw_formats.md §A8)")
        ins = raw.read_ins(path)
        vehicle = gtm.vehicle_poses_from_ins(ins.poses, read_extrinsics(root, "ins"))
        vehicle = vehicle.copy()
        vehicle[:, :3, 3] -= ins.poses[0, :3, 3]  # local NED: origin at the first INS position
        return PoseSource(ins.timestamps, vehicle, path)
    raise ConfigError(f"extract.robotcar: unknown pose source {source!r}; expected 'vo' or 'ins'")


def camera_poses(source: PoseSource, times: np.ndarray, g_camera_image: np.ndarray) -> np.ndarray:
    """``(N, 4, 4)`` ``T_world_cam`` at ``times`` (NaN outside the pose source's span)."""
    t = np.asarray(times, dtype=np.int64)
    out = np.full((len(t), 4, 4), np.nan)
    inside = (t >= source.times[0]) & (t <= source.times[-1])
    if inside.any():
        out[inside] = raw.interpolate_poses(source.times, source.vehicle, t[inside]) @ g_camera_image
    return out


@dataclass(frozen=True, eq=False)
class RunInputs:
    """One run's frames as read: every line of ``stereo.timestamps`` with its chunk, whether its PNG is
    present and its ``T_world_cam``; the files whose content (``content_files``) or names (``png_files``)
    the run's output depends on."""

    name: str
    condition: str
    folder: Path
    timestamps: np.ndarray  # (N,) int64, stereo.timestamps order
    chunks: np.ndarray  # (N,) int64
    png_present: np.ndarray  # (N,) bool
    t_world_cam: np.ndarray  # (N, 4, 4), NaN where no pose
    content_files: tuple[Path, ...]
    png_files: tuple[Path, ...]

    def png(self, i: int) -> Path:
        """The raw PNG of line ``i``."""
        return self.folder / IMAGE_DIR / f"{int(self.timestamps[i])}.png"

    @property
    def has_pose(self) -> np.ndarray:
        """``(N,)`` bool: the frame has a pose (inside the pose source's span)."""
        return np.isfinite(self.t_world_cam[:, 0, 0])


def load_run(root: Path, name: str, condition: str, cfg: RobotCarExtractConfig, camera: Camera) -> RunInputs:
    """The frames of run ``name`` (module docstring), posed with ``cfg.motion_source``."""
    folder = root / name
    if not folder.is_dir():
        raise DataError(f"{folder}: expected the run folder of {name} (docs/reference/raw_formats.md §A1), "
                        "got no such directory")
    ts_path = require_file(folder / STEREO_TIMESTAMPS,
                       "the stereo frame list stereo.timestamps (docs/reference/raw_formats.md §A2)")
    table = raw.read_timestamps(ts_path)
    image_dir = folder / IMAGE_DIR
    if not image_dir.is_dir():
        raise DataError(f"{image_dir}: expected the stereo/left PNG folder (docs/reference/raw_formats.md §A1), "
                        "got no such directory")
    names = {e.name for e in os.scandir(image_dir) if e.is_file()}
    present = np.array([f"{int(t)}.png" in names for t in table[:, 0]], dtype=bool)
    source = load_pose_source(root, folder, cfg.motion_source)
    poses = camera_poses(source, table[:, 0], camera.model.G_camera_image)
    content = [ts_path, source.path]
    content += [p for p in (folder / LMS_TIMESTAMPS, folder / INS_FILE, folder / VO_FILE) if p.is_file()]
    pngs = tuple(image_dir / n for n in sorted(names) if n.endswith(".png"))
    return RunInputs(
        name,
        condition,
        folder,
        table[:, 0].copy(),
        table[:, 1].copy(),
        present,
        poses,
        tuple(sorted(set(content))),
        pngs,
    )

