"""nuScenes (devkit 1.2.0) raw-format writer for the synthetic driving world.

The authority for every rule here is ``docs/reference/raw_formats.md`` Part B (the format) and
Part C2 (the writer checklist); section numbers (B1..B8, C2.n) are cited in the docstrings.

What gets written under ``root`` (B1):

* ``<version>/<table>.json``: all 13 tables (B2). The annotation tables are empty lists, as in the real
  ``v1.0-test``. ``visibility`` holds the 4 standard levels.
* ``samples/CAM_FRONT/<log>__CAM_FRONT__<us>.jpg`` (keyframes) and ``sweeps/CAM_FRONT/...`` (the rest),
  1600x900 JPEG.
* ``samples/LIDAR_TOP/<log>__LIDAR_TOP__<us>.pcd.bin``: headerless little-endian float32, 5 per point
  (x, y, z, intensity, ring) in the LIDAR_TOP frame (B4). **Only LIDAR_TOP keyframes are written, no
  lidar sweeps**, so the LIDAR_TOP ``prev``/``next`` chain runs through keyframes only (0.5 s apart), and
  ``LidarPointCloud.from_file_multisweep`` would step from keyframe to keyframe.
* ``maps/<token>.png``: one small uint8 semantic-prior mask per location (B2, C2.2).
* ``synthetic_gt/depth/<CAM_FRONT sample_data token>.png``: 900x1600 z-depth in metres for every
  CAM_FRONT image as a 16-bit PNG holding ``round(depth * 256)``, 0 = invalid
  (:mod:`pipeline.data.depth_png`). ``depth[v, u]`` is the depth seen through the pixel *centre*
  ``(u, v)``; integer coordinates are pixel centres, the convention of ``u = fx x/z + cx`` that the
  devkit applies with ``camera_intrinsic`` (B5).
* ``synthetic_gt/scenes.json``: per scene name, token, split, condition, counts and the orchestrator's
  metadata (world seed, trajectory id, ...).
* ``synthetic_gt/scene_parts/<scene>.json``: the finished rows of each scene. ``finalize`` builds the
  tables from these files, so scenes can be written by several writer objects (or processes) on the
  same root and merged by one ``finalize`` call.

Determinism: tokens are md5 digests of stable strings, every table is sorted by (scene name, channel,
timestamp) whatever order the frames were written in, JSON floats are ``repr`` floats, and the
encoders (cv2 JPEG/PNG) are deterministic, so a rerun is byte-identical. Every file is
written to a temporary name and moved into place with ``os.replace``.

Frames (B3, C2.4): ego x forward, y left, z up; CAM_FRONT x right, y down, z forward; LIDAR_TOP
x right, y forward, z up. A 4x4 ``T_a_b`` maps coordinates in frame ``b`` to frame ``a``.
Quaternions are ``[w, x, y, z]`` with ``w >= 0``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipeline.data.depth_png import DENSE_DEPTH_PNG_PARAMS, encode_depth_png
from pipeline.data.nuscenes.conditions import CONDITIONS, condition_from_description
from pipeline.geometry.transforms import matrix_to_quat_wxyz, rot_z
from pipeline.utils.atomic import atomic_write_bytes

# --------------------------------------------------------------------------------------------------
# Constants
# --------------------------------------------------------------------------------------------------

DEFAULT_VERSION = "v1.0-trainval"  # the official train/val helpers need a version ending in 'trainval' (B2)
CAM_CHANNEL = "CAM_FRONT"
LIDAR_CHANNEL = "LIDAR_TOP"
CHANNELS = (CAM_CHANNEL, LIDAR_CHANNEL)  # fixed order used when sorting table rows
SENSOR_MODALITY = {CAM_CHANNEL: "camera", LIDAR_CHANNEL: "lidar"}  # sensor.modality (B3)

IMAGE_WIDTH = 1600  # real nuScenes camera size (B3 "Real sensor facts")
IMAGE_HEIGHT = 900
JPEG_QUALITY = 92  # fixed so reruns are byte-identical
PNG_COMPRESSION = 9
LIDAR_POINT_DIMS = 5  # x, y, z, intensity, ring (B4)

# Real CAM_FRONT intrinsics (v1.0 calibrated_sensor record), valid at 1600x900.
CAM_FRONT_FX = 1266.417203046554
CAM_FRONT_CX = 816.2670197447984
CAM_FRONT_CY = 491.50706579294757
# Sensor mounting in the ego frame (metres), close to the real calibrated_sensor translations.
CAM_FRONT_TRANSLATION = (1.70079118954, 0.0159456324149, 1.51095763913)
LIDAR_TOP_TRANSLATION = (0.943713, 0.0, 1.84023)
# Columns = camera axes (x right, y down, z forward) written in ego axes (x fwd, y left, z up).
R_EGO_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
R_EGO_CAM.setflags(write=False)
LIDAR_TOP_YAW_RAD = -np.pi / 2  # -90 deg yaw: lidar x right, y forward, z up (B3)

KEYFRAME_HZ = 2.0  # samples (B3)
CAMERA_HZ = 12.0  # real camera sweep rate; 6 camera frames per sample
US_PER_S = 1_000_000

# HDL-32E (B3: LIDAR_TOP is a 32-beam HDL-32E). Elevations evenly spaced, ring 0 = lowest beam
# (the ROS velodyne driver's convention; the nuScenes ring order is not documented: INF).
HDL32E_NUM_BEAMS = 32
HDL32E_MIN_ELEVATION_DEG = -30.67
HDL32E_MAX_ELEVATION_DEG = 10.67
# ~695 k points/s at 20 Hz = ~34.7 k points per revolution = 1085 azimuth steps of 32 beams.
HDL32E_AZIMUTH_STEPS_20HZ = 1085

POSE_Z_TOLERANCE_M = 1e-6  # ego_pose z must be 0 (B3); the written value is exactly 0.0
ROTATION_TOLERANCE = 1e-6  # |R^T R - I| allowed in input poses

SCENE_NAME_RE = re.compile(r"^scene-\d{4}$")  # CAN regex and split-list format (B3, B8)
DATE_RE = re.compile(r"^\d{4}-\d{2}-\d{2}$")  # log.date_captured (B3)
# Scene ids the CAN-bus API refuses (B8: 161-168, 170-176, 309-314; 169 is avoided too).
CAN_BUS_BLACKLIST_IDS = frozenset(range(161, 177)) | frozenset(range(309, 315))

SPLITS = ("train", "val")
REAL_LOCATIONS = ("singapore-onenorth", "singapore-hollandvillage", "singapore-queenstown", "boston-seaport")

# The 4 standard visibility levels (tokens '1'..'4' as in real data, B2 "tokens").
VISIBILITY_LEVELS = (
    ("1", "v0-40", "visibility of whole object is between 0 and 40%"),
    ("2", "v40-60", "visibility of whole object is between 40 and 60%"),
    ("3", "v60-80", "visibility of whole object is between 60 and 80%"),
    ("4", "v80-100", "visibility of whole object is between 80 and 100%"),
)
MAP_CATEGORY = "semantic_prior"
DEFAULT_MAP_MASK_SIZE_PX = 100  # 10 m x 10 m at the devkit's 0.1 m/px (B2)
MAP_FOREGROUND = 255

TABLE_NAMES = (
    "category",
    "attribute",
    "visibility",
    "instance",
    "sensor",
    "calibrated_sensor",
    "ego_pose",
    "log",
    "scene",
    "sample",
    "sample_data",
    "sample_annotation",
    "map",
)
SCENE_TABLES = ("scene", "log", "sample", "sample_data", "ego_pose", "calibrated_sensor")
GT_DIR = "synthetic_gt"
DEPTH_DIR = f"{GT_DIR}/depth"
PARTS_DIR = f"{GT_DIR}/scene_parts"
SCENES_JSON = f"{GT_DIR}/scenes.json"
TOKEN_NAMESPACE = "promptmono-synthetic-nuscenes"


# --------------------------------------------------------------------------------------------------
# Small pure helpers
# --------------------------------------------------------------------------------------------------


def make_token(*parts: object) -> str:
    """Deterministic 32-char lowercase hex token (md5 of a namespaced stable string; B2 'tokens')."""
    key = "/".join([TOKEN_NAMESPACE, *map(str, parts)])
    return hashlib.md5(key.encode("utf-8")).hexdigest()


def se3(rotation: np.ndarray, translation: Sequence[float]) -> np.ndarray:
    """4x4 rigid transform ``[R t; 0 1]``."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def camera_intrinsic_matrix() -> np.ndarray:
    """The real CAM_FRONT K (3x3, float64) at 1600x900; ``calibrated_sensor.camera_intrinsic`` (B3)."""
    return np.array([[CAM_FRONT_FX, 0.0, CAM_FRONT_CX], [0.0, CAM_FRONT_FX, CAM_FRONT_CY], [0.0, 0.0, 1.0]])


def default_T_ego_cam() -> np.ndarray:
    """CAM_FRONT -> ego (4x4): camera x right/y down/z forward, mounted at ``CAM_FRONT_TRANSLATION``."""
    return se3(R_EGO_CAM, CAM_FRONT_TRANSLATION)


def default_T_ego_lidar() -> np.ndarray:
    """LIDAR_TOP -> ego (4x4): -90 deg yaw, so lidar x right, y forward, z up (B3)."""
    return se3(rot_z(LIDAR_TOP_YAW_RAD), LIDAR_TOP_TRANSLATION)


def scene_id(name: str) -> int:
    """Integer id of ``scene-XXXX`` (B3); ValueError for other names."""
    if not SCENE_NAME_RE.match(name):
        raise ValueError(f"scene name {name!r} does not match {SCENE_NAME_RE.pattern}")
    return int(name.split("-")[1])


def is_can_bus_blacklisted(name: str) -> bool:
    """True for the scene ids the CAN-bus API refuses (B8)."""
    return scene_id(name) in CAN_BUS_BLACKLIST_IDS


def official_split_scenes() -> dict[str, list[str]]:
    """``nuscenes.utils.splits.create_splits_scenes()`` from the installed devkit (B6)."""
    from nuscenes.utils.splits import create_splits_scenes  # lazy: importing the devkit takes ~1 s

    return create_splits_scenes()


def official_scene_names(split: str, count: int, offset: int = 0) -> list[str]:
    """``count`` real scene names of the official ``split`` ('train' or 'val'), sorted by name,
    skipping the CAN-bus blacklist (B6, B8), starting at position ``offset`` of that filtered list.

    Real names are what lets ``create_splits_scenes()`` work unchanged on the synthetic set (B6).
    """
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if count < 0 or offset < 0:
        raise ValueError("count and offset must be >= 0")
    names = sorted(n for n in official_split_scenes()[split] if not is_can_bus_blacklisted(n))
    if offset + count > len(names):
        raise ValueError(f"split {split!r} has only {len(names)} usable names, asked for {offset}+{count}")
    return names[offset : offset + count]


def hdl32e_beam_directions(azimuth_steps: int = HDL32E_AZIMUTH_STEPS_20HZ) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions of one HDL-32E revolution in the LIDAR_TOP frame (x right, y forward, z up; B3).

    Returns ``(directions (N, 3) float64, ring (N,) int64)`` with ``N = 32 * azimuth_steps``, azimuth-major
    (one column of 32 beams per azimuth step, as real nuScenes sweeps are stored). Elevations run evenly
    from -30.67 deg (ring 0) to +10.67 deg (ring 31). Azimuth ``a_k = 2 pi k / azimuth_steps`` is measured
    from the sensor +y (forward) axis, clockwise seen from above (towards +x), like the HDL-32E spin.
    """
    if azimuth_steps < 1:
        raise ValueError("azimuth_steps must be >= 1")
    elevation = np.deg2rad(np.linspace(HDL32E_MIN_ELEVATION_DEG, HDL32E_MAX_ELEVATION_DEG, HDL32E_NUM_BEAMS))
    azimuth = 2.0 * np.pi * np.arange(azimuth_steps) / azimuth_steps
    az, el = np.meshgrid(azimuth, elevation, indexing="ij")  # (steps, 32)
    directions = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)
    ring = np.broadcast_to(np.arange(HDL32E_NUM_BEAMS), az.shape)
    return directions.reshape(-1, 3), ring.reshape(-1).astype(np.int64)


def plan_timestamps(
    start_us: int,
    n_samples: int,
    camera_hz: float = CAMERA_HZ,
    keyframe_hz: float = KEYFRAME_HZ,
    lidar_offset_us: int = 0,
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """A regular plan: ``(camera_timestamps_us, lidar_keyframe_timestamps_us)``.

    Camera frames at ``camera_hz`` from ``start_us`` up to the last keyframe (no trailing sweeps, so every
    sweep has a following sample, B3); LIDAR_TOP keyframes at ``keyframe_hz``, shifted by ``lidar_offset_us``
    (keep it 0 with moving objects: the projection check then compares the same instant).
    """
    ratio = camera_hz / keyframe_hz
    if n_samples < 1 or abs(ratio - round(ratio)) > 1e-9:
        raise ValueError("need n_samples >= 1 and camera_hz an integer multiple of keyframe_hz")
    frames_per_sample = int(round(ratio))
    if abs(lidar_offset_us) * camera_hz * 2 >= US_PER_S:
        raise ValueError("lidar_offset_us must be under half a camera period")
    n_cam = (n_samples - 1) * frames_per_sample + 1
    camera = tuple(int(start_us + round(k * US_PER_S / camera_hz)) for k in range(n_cam))
    lidar = tuple(camera[j * frames_per_sample] + int(lidar_offset_us) for j in range(n_samples))
    return camera, lidar


def select_camera_keyframes(camera_us: Sequence[int], lidar_us: Sequence[int]) -> tuple[int, ...]:
    """Index of the CAM_FRONT frame closest in time to each LIDAR_TOP keyframe (earlier wins a tie).

    Each sample = one LIDAR_TOP keyframe + that camera frame. The picks must be distinct, and no camera
    frame may follow the last pick (a sweep points at the *next* sample, B3).
    """
    cam = np.asarray(camera_us, dtype=np.int64)
    picks = tuple(int(np.argmin(np.abs(cam - np.int64(t)))) for t in lidar_us)
    if any(b <= a for a, b in zip(picks, picks[1:])):
        raise ValueError(f"two LIDAR_TOP keyframes share a CAM_FRONT keyframe: picks {picks}")
    if picks and picks[-1] != len(cam) - 1:
        raise ValueError("CAM_FRONT frames after the last keyframe would have no following sample")
    return picks


def check_rigid(t: np.ndarray, what: str) -> np.ndarray:
    """Validate a 4x4 proper rigid transform and return it as float64."""
    t = np.asarray(t, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"{what}: expected a finite 4x4 matrix, got shape {t.shape}")
    rot = t[:3, :3]
    if (
        np.abs(rot.T @ rot - np.eye(3)).max() > ROTATION_TOLERANCE
        or np.linalg.det(rot) <= 0
        or not np.array_equal(t[3], [0.0, 0.0, 0.0, 1.0])
    ):
        raise ValueError(f"{what}: not a proper rigid transform")
    return t


def rigid_to_record(t: np.ndarray, what: str) -> tuple[list[float], list[float]]:
    """``(translation [x, y, z], rotation [w, x, y, z] with w >= 0)`` as plain floats (B3)."""
    t = check_rigid(t, what)
    quat = matrix_to_quat_wxyz(t[:3, :3])
    return [float(v) for v in t[:3, 3]], [float(v) for v in quat]


def ego_pose_to_record(t_global_ego: np.ndarray) -> tuple[list[float], list[float]]:
    """ego -> global pose as ``(translation, rotation)``; z must be 0 and is written as exactly 0.0 (B3)."""
    translation, rotation = rigid_to_record(t_global_ego, "T_global_ego")
    if abs(translation[2]) > POSE_Z_TOLERANCE_M:
        raise ValueError(f"ego_pose z must be 0 (docs/reference/raw_formats.md §B3), got {translation[2]}")
    translation[2] = 0.0
    return translation, rotation


def camera_filename(log_name: str, timestamp_us: int, is_key_frame: bool) -> str:
    """``samples|sweeps/CAM_FRONT/<log>__CAM_FRONT__<us>.jpg`` (B1)."""
    folder = "samples" if is_key_frame else "sweeps"
    return f"{folder}/{CAM_CHANNEL}/{log_name}__{CAM_CHANNEL}__{int(timestamp_us)}.jpg"


def lidar_filename(log_name: str, timestamp_us: int) -> str:
    """``samples/LIDAR_TOP/<log>__LIDAR_TOP__<us>.pcd.bin`` (B1, B4: must end in .bin)."""
    return f"samples/{LIDAR_CHANNEL}/{log_name}__{LIDAR_CHANNEL}__{int(timestamp_us)}.pcd.bin"


def depth_filename(camera_token: str) -> str:
    """Ground-truth depth of one CAM_FRONT sample_data, relative to the dataroot."""
    return f"{DEPTH_DIR}/{camera_token}.png"


def map_filename(map_token: str) -> str:
    """``maps/<hash>.png`` (B1)."""
    return f"maps/{map_token}.png"


# --------------------------------------------------------------------------------------------------
# Encoders and atomic writes
# --------------------------------------------------------------------------------------------------


def encode_jpeg(image_rgb: np.ndarray) -> bytes:
    """JPEG bytes of an RGB uint8 image at fixed quality, baseline, 4:2:0 (deterministic)."""
    params = [
        cv2.IMWRITE_JPEG_QUALITY,
        JPEG_QUALITY,
        cv2.IMWRITE_JPEG_PROGRESSIVE,
        0,
        cv2.IMWRITE_JPEG_OPTIMIZE,
        0,
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420,
    ]
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image_rgb[..., ::-1]), params)
    if not ok:
        raise RuntimeError("cv2 failed to encode a JPEG")
    return buf.tobytes()


def encode_png(mask: np.ndarray) -> bytes:
    """PNG bytes of a 2-D uint8 mask."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(mask), [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:
        raise RuntimeError("cv2 failed to encode a PNG")
    return buf.tobytes()


def encode_pcd_bin(points: np.ndarray) -> bytes:
    """Headerless little-endian float32 x5, point after point (B4)."""
    return np.ascontiguousarray(points, dtype="<f4").tobytes()


def dumps_json(obj: Any) -> bytes:
    """Deterministic JSON: field order as built, ``repr`` floats, no NaN, ``indent=0`` (one field per
    line, no indentation, like the real tables), trailing newline."""
    return (json.dumps(obj, indent=0, ensure_ascii=True, allow_nan=False) + "\n").encode("ascii")


def default_map_mask() -> np.ndarray:
    """A small all-foreground uint8 mask (the flat synthetic world is drivable everywhere; B2)."""
    return np.full((DEFAULT_MAP_MASK_SIZE_PX, DEFAULT_MAP_MASK_SIZE_PX), MAP_FOREGROUND, dtype=np.uint8)


# --------------------------------------------------------------------------------------------------
# What to write
# --------------------------------------------------------------------------------------------------

ArrayOrFactory = np.ndarray | Callable[[], np.ndarray]


def _materialise(value: ArrayOrFactory) -> np.ndarray:
    return np.asarray(value() if callable(value) else value)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One CAM_FRONT image. ``image_rgb``: uint8 (900, 1600, 3) RGB; ``depth``: float32 (900, 1600)
    z-depth in metres at pixel centres, 0 = invalid. Either may be a zero-argument callable, called once
    at write time. Keyframe or sweep is decided by the scene plan, not by the caller."""

    timestamp_us: int
    T_global_ego: np.ndarray
    image_rgb: ArrayOrFactory
    depth: ArrayOrFactory


@dataclass(frozen=True, eq=False)
class LidarFrame:
    """One LIDAR_TOP keyframe: ``points`` (N, 5) x, y, z, intensity, ring in the LIDAR_TOP frame (B4)."""

    timestamp_us: int
    T_global_ego: np.ndarray
    points: np.ndarray


@dataclass(frozen=True, eq=False)
class SceneSpec:
    """Everything about a scene that is known before rendering (B3 scene/log fields).

    ``camera_timestamps_us`` lists every CAM_FRONT frame (keyframes and sweeps), ``lidar_timestamps_us``
    the LIDAR_TOP keyframes (one sample each). ``metadata`` is any JSON-able dict copied into
    ``synthetic_gt/scenes.json`` (world seed, trajectory id, ...).
    """

    name: str
    description: str
    location: str
    log_name: str
    date_captured: str
    split: str
    condition: str
    camera_timestamps_us: tuple[int, ...]
    lidar_timestamps_us: tuple[int, ...]
    vehicle: str = "n015"
    metadata: Mapping[str, Any] = field(default_factory=dict)
    T_ego_cam: np.ndarray = field(default_factory=default_T_ego_cam)
    T_ego_lidar: np.ndarray = field(default_factory=default_T_ego_lidar)
    camera_intrinsic: np.ndarray = field(default_factory=camera_intrinsic_matrix)

    def __post_init__(self) -> None:
        object.__setattr__(self, "camera_timestamps_us", tuple(int(t) for t in self.camera_timestamps_us))
        object.__setattr__(self, "lidar_timestamps_us", tuple(int(t) for t in self.lidar_timestamps_us))
        if is_can_bus_blacklisted(self.name):  # also checks the name pattern
            raise ValueError(f"{self.name} is on the CAN-bus blacklist (docs/reference/raw_formats.md §B8)")
        if self.split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {self.split!r}")
        if self.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {CONDITIONS}, got {self.condition!r}")
        if condition_from_description(self.description) != self.condition:
            raise ValueError(f"description {self.description!r} does not give condition {self.condition!r} (B6)")
        if not DATE_RE.match(self.date_captured):
            raise ValueError(f"date_captured must be YYYY-MM-DD, got {self.date_captured!r}")
        if not self.log_name or "/" in self.log_name or "__" in self.log_name:
            raise ValueError(f"bad log_name {self.log_name!r}")
        for what, ts in (("camera", self.camera_timestamps_us), ("lidar", self.lidar_timestamps_us)):
            if not ts or any(b <= a for a, b in zip(ts, ts[1:])) or ts[0] < 0:
                raise ValueError(f"{what} timestamps must be non-empty, >= 0 and strictly increasing")
        check_rigid(self.T_ego_cam, "T_ego_cam")
        check_rigid(self.T_ego_lidar, "T_ego_lidar")
        k = np.asarray(self.camera_intrinsic, dtype=np.float64)
        if k.shape != (3, 3) or not np.array_equal(k[2], [0.0, 0.0, 1.0]):
            raise ValueError("camera_intrinsic must be 3x3 with last row [0, 0, 1]")
        json.dumps(dict(self.metadata), allow_nan=False)  # must be JSON-able


@dataclass(frozen=True)
class ScenePlan:
    """Tokens and keyframe choices of one scene, fixed when the scene is added."""

    scene_name: str
    scene_token: str
    sample_timestamps_us: tuple[int, ...]  # = LIDAR_TOP keyframe times
    sample_tokens: tuple[str, ...]
    camera_timestamps_us: tuple[int, ...]
    camera_keyframe_index: tuple[int, ...]  # per sample: index into camera_timestamps_us
    camera_sample_index: tuple[int, ...]  # per camera frame: index of the sample it belongs to

    def is_camera_keyframe(self, timestamp_us: int) -> bool:
        """Whether the CAM_FRONT frame at ``timestamp_us`` is a keyframe (goes to ``samples/``)."""
        i = self.camera_timestamps_us.index(int(timestamp_us))
        return i in self.camera_keyframe_index

    def camera_token(self, timestamp_us: int) -> str:
        """sample_data (= ego_pose) token of the CAM_FRONT frame at ``timestamp_us``."""
        return sample_data_token(self.scene_name, CAM_CHANNEL, timestamp_us)

    def lidar_token(self, timestamp_us: int) -> str:
        """sample_data (= ego_pose) token of the LIDAR_TOP keyframe at ``timestamp_us``."""
        return sample_data_token(self.scene_name, LIDAR_CHANNEL, timestamp_us)


def sample_data_token(scene_name: str, channel: str, timestamp_us: int) -> str:
    """Token of a sample_data record, shared with its ego_pose as in real data (B2)."""
    return make_token("sample_data", scene_name, channel, int(timestamp_us))


def make_scene_plan(spec: SceneSpec) -> ScenePlan:
    """Keyframe choice and tokens for ``spec`` (each sample = LIDAR_TOP keyframe + closest CAM_FRONT)."""
    picks = select_camera_keyframes(spec.camera_timestamps_us, spec.lidar_timestamps_us)
    # A sweep belongs to the first keyframe at or after it (B3: "points to the sample that follows").
    sample_index = tuple(int(np.searchsorted(picks, i)) for i in range(len(spec.camera_timestamps_us)))
    return ScenePlan(
        scene_name=spec.name,
        scene_token=make_token("scene", spec.name),
        sample_timestamps_us=spec.lidar_timestamps_us,
        sample_tokens=tuple(make_token("sample", spec.name, t) for t in spec.lidar_timestamps_us),
        camera_timestamps_us=spec.camera_timestamps_us,
        camera_keyframe_index=picks,
        camera_sample_index=sample_index,
    )


# --------------------------------------------------------------------------------------------------
# Row builders (B3 field order)
# --------------------------------------------------------------------------------------------------


def sensor_token(channel: str) -> str:
    return make_token("sensor", channel)


def log_token(log_name: str) -> str:
    return make_token("log", log_name)


def map_token(location: str) -> str:
    return make_token("map", location)


def sensor_rows() -> list[dict]:
    """The ``sensor`` table: CAM_FRONT (camera) and LIDAR_TOP (lidar) (B3)."""
    return [{"token": sensor_token(c), "channel": c, "modality": SENSOR_MODALITY[c]} for c in CHANNELS]


def visibility_rows() -> list[dict]:
    """The 4 standard visibility levels (B3)."""
    return [{"description": d, "token": t, "level": lvl} for t, lvl, d in VISIBILITY_LEVELS]


def calibrated_sensor_row(scene_name: str, channel: str, t_ego_sensor: np.ndarray, intrinsic) -> dict:
    """sensor -> ego calibration; ``camera_intrinsic`` is ``[]`` for non-cameras (B3, C2.4)."""
    translation, rotation = rigid_to_record(t_ego_sensor, f"T_ego_{channel}")
    k = [] if intrinsic is None else [[float(v) for v in row] for row in np.asarray(intrinsic, np.float64)]
    return {
        "token": make_token("calibrated_sensor", scene_name, channel),
        "sensor_token": sensor_token(channel),
        "translation": translation,
        "rotation": rotation,
        "camera_intrinsic": k,
    }


def _chain(tokens: Sequence[str]) -> list[tuple[str, str]]:
    """``(prev, next)`` per position of an ordered token list, ``""`` at the ends (B3)."""
    return [(tokens[i - 1] if i > 0 else "", tokens[i + 1] if i + 1 < len(tokens) else "") for i in range(len(tokens))]


# --------------------------------------------------------------------------------------------------
# The writer
# --------------------------------------------------------------------------------------------------


@dataclass
class _SceneState:
    spec: SceneSpec
    plan: ScenePlan
    camera_poses: dict[int, tuple[list[float], list[float]]] = field(default_factory=dict)
    lidar_poses: dict[int, tuple[list[float], list[float]]] = field(default_factory=dict)


class NuScenesWriter:
    """Streams one synthetic nuScenes tree to disk (see the module docstring for the layout).

    Usage: ``add_scene`` (returns the plan), then ``write_camera_frame`` / ``write_lidar_frame`` for every
    planned timestamp in any order, ``end_scene`` (optional; ``finalize`` ends open scenes), ``finalize``.
    Images, point clouds and depth maps go to disk at once; only poses are kept in memory.
    """

    def __init__(
        self, root: str | os.PathLike, version: str = DEFAULT_VERSION, map_masks: Mapping[str, np.ndarray] | None = None
    ) -> None:
        self.root = Path(root)
        self.version = version
        self.map_masks = dict(map_masks or {})
        self._scenes: dict[str, _SceneState] = {}

    # ---- scenes -----------------------------------------------------------------------------------

    def add_scene(self, spec: SceneSpec) -> ScenePlan:
        """Register a scene; returns its plan (keyframe choice and tokens)."""
        if spec.name in self._scenes:
            raise ValueError(f"scene {spec.name} already added")
        if not self.version.endswith("trainval"):
            raise ValueError("train/val scene names need a version ending in 'trainval' "
                             "(docs/reference/raw_formats.md §B2, B6)")
        if spec.name not in official_split_scenes()[spec.split]:
            raise ValueError(f"{spec.name} is not in the official {spec.split!r} split (B6)")
        plan = make_scene_plan(spec)
        self._scenes[spec.name] = _SceneState(spec, plan)
        return plan

    def plan(self, scene_name: str) -> ScenePlan:
        """The plan of an added scene."""
        return self._state(scene_name).plan

    def _state(self, scene_name: str) -> _SceneState:
        if scene_name not in self._scenes:
            raise KeyError(f"scene {scene_name} was not added (or was already ended)")
        return self._scenes[scene_name]

    # ---- frames -----------------------------------------------------------------------------------

    def write_camera_frame(self, scene_name: str, frame: CameraFrame) -> str:
        """Write the JPEG and the ground-truth depth of one planned CAM_FRONT frame; returns its token."""
        state = self._state(scene_name)
        ts = int(frame.timestamp_us)
        if ts not in state.plan.camera_timestamps_us:
            raise ValueError(f"{scene_name}: CAM_FRONT timestamp {ts} is not in the plan")
        if ts in state.camera_poses:
            raise ValueError(f"{scene_name}: CAM_FRONT frame {ts} written twice")
        pose = ego_pose_to_record(frame.T_global_ego)
        image = _materialise(frame.image_rgb)
        if image.shape != (IMAGE_HEIGHT, IMAGE_WIDTH, 3) or image.dtype != np.uint8:
            raise ValueError(f"image must be uint8 ({IMAGE_HEIGHT}, {IMAGE_WIDTH}, 3), got {image.dtype} {image.shape}")
        depth = _materialise(frame.depth)
        if depth.shape != (IMAGE_HEIGHT, IMAGE_WIDTH) or depth.dtype != np.float32:
            raise ValueError(f"depth must be float32 ({IMAGE_HEIGHT}, {IMAGE_WIDTH}), got {depth.dtype} {depth.shape}")
        if not np.all(np.isfinite(depth)) or depth.min() < 0:
            raise ValueError("depth must be finite and >= 0 (0 = invalid)")
        token = state.plan.camera_token(ts)
        name = camera_filename(state.spec.log_name, ts, state.plan.is_camera_keyframe(ts))
        atomic_write_bytes(self.root / name, encode_jpeg(image))
        atomic_write_bytes(self.root / depth_filename(token), encode_depth_png(depth, DENSE_DEPTH_PNG_PARAMS))
        state.camera_poses[ts] = pose
        return token

    def write_lidar_frame(self, scene_name: str, frame: LidarFrame) -> str:
        """Write one planned LIDAR_TOP keyframe ``.pcd.bin``; returns its token."""
        state = self._state(scene_name)
        ts = int(frame.timestamp_us)
        if ts not in state.plan.sample_timestamps_us:
            raise ValueError(f"{scene_name}: LIDAR_TOP timestamp {ts} is not a planned keyframe")
        if ts in state.lidar_poses:
            raise ValueError(f"{scene_name}: LIDAR_TOP frame {ts} written twice")
        pose = ego_pose_to_record(frame.T_global_ego)
        points = np.asarray(frame.points)
        if points.ndim != 2 or points.shape[1] != LIDAR_POINT_DIMS or not np.all(np.isfinite(points)):
            raise ValueError(f"points must be finite (N, {LIDAR_POINT_DIMS}), got {points.shape}")
        atomic_write_bytes(self.root / lidar_filename(state.spec.log_name, ts), encode_pcd_bin(points))
        state.lidar_poses[ts] = pose
        return state.plan.lidar_token(ts)

    # ---- ending -----------------------------------------------------------------------------------

    def end_scene(self, scene_name: str) -> Path:
        """Check that every planned frame was written and store the scene's rows in its part file."""
        state = self._state(scene_name)
        missing_cam = sorted(set(state.plan.camera_timestamps_us) - set(state.camera_poses))
        missing_lidar = sorted(set(state.plan.sample_timestamps_us) - set(state.lidar_poses))
        if missing_cam or missing_lidar:
            raise ValueError(f"{scene_name}: frames not written: CAM_FRONT {missing_cam}, LIDAR_TOP {missing_lidar}")
        part = scene_part(state.spec, state.plan, state.camera_poses, state.lidar_poses)
        path = self.root / PARTS_DIR / f"{scene_name}.json"
        atomic_write_bytes(path, dumps_json(part))
        del self._scenes[scene_name]
        return path

    def finalize(self, expected_scenes: Sequence[str] | None = None) -> dict[str, int]:
        """End open scenes, then write the 13 tables, the map PNGs and ``synthetic_gt/scenes.json``
        from every part file under the root. ``expected_scenes`` (if given) must equal the parts found.
        Returns the row count of every table."""
        for name in sorted(self._scenes):
            self.end_scene(name)
        parts = [json.loads(p.read_text()) for p in sorted((self.root / PARTS_DIR).glob("scene-*.json"))]
        found = [p["gt"]["name"] for p in parts]
        if expected_scenes is not None and sorted(expected_scenes) != found:
            raise ValueError(f"scene parts {found} differ from the expected scenes {sorted(expected_scenes)}")
        if not parts:
            raise ValueError("no scenes to write")
        tables = merge_parts(parts)
        for location in sorted({p["location"] for p in parts}):
            mask = self.map_masks.get(location, default_map_mask())
            if mask.ndim != 2 or mask.dtype != np.uint8:
                raise ValueError(f"map mask of {location} must be 2-D uint8")
            atomic_write_bytes(self.root / map_filename(map_token(location)), encode_png(mask))
        for name in TABLE_NAMES:
            atomic_write_bytes(self.root / self.version / f"{name}.json", dumps_json(tables[name]))
        gt = {"version": self.version, "n_scenes": len(parts), "scenes": [p["gt"] for p in parts]}
        atomic_write_bytes(self.root / SCENES_JSON, dumps_json(gt))
        return {name: len(tables[name]) for name in TABLE_NAMES}


def scene_part(
    spec: SceneSpec,
    plan: ScenePlan,
    camera_poses: Mapping[int, tuple[list, list]],
    lidar_poses: Mapping[int, tuple[list, list]],
) -> dict:
    """All rows one scene contributes (scene, log, sample, sample_data, ego_pose, calibrated_sensor)
    plus its ``scenes.json`` entry. Pure: the same inputs give the same dict."""
    n = len(plan.sample_tokens)
    samples = [
        {"token": tok, "timestamp": ts, "prev": prev, "next": nxt, "scene_token": plan.scene_token}
        for tok, ts, (prev, nxt) in zip(plan.sample_tokens, plan.sample_timestamps_us, _chain(plan.sample_tokens))
    ]
    cam_cs = calibrated_sensor_row(spec.name, CAM_CHANNEL, spec.T_ego_cam, spec.camera_intrinsic)
    lidar_cs = calibrated_sensor_row(spec.name, LIDAR_CHANNEL, spec.T_ego_lidar, None)
    keyframes = set(plan.camera_keyframe_index)

    sample_data, ego_poses = [], []

    def add(channel: str, timestamps: Sequence[int], poses: Mapping, cs_token: str, sample_of, key_of) -> None:
        tokens = [sample_data_token(spec.name, channel, t) for t in timestamps]
        for i, (tok, ts, (prev, nxt)) in enumerate(zip(tokens, timestamps, _chain(tokens))):
            is_key = key_of(i)
            is_cam = channel == CAM_CHANNEL
            sample_data.append(
                {
                    "token": tok,
                    "sample_token": plan.sample_tokens[sample_of(i)],
                    "ego_pose_token": tok,
                    "calibrated_sensor_token": cs_token,
                    "timestamp": ts,
                    "fileformat": "jpg" if is_cam else "pcd",
                    "is_key_frame": is_key,
                    "height": IMAGE_HEIGHT if is_cam else 0,
                    "width": IMAGE_WIDTH if is_cam else 0,
                    "filename": camera_filename(spec.log_name, ts, is_key)
                    if is_cam
                    else lidar_filename(spec.log_name, ts),
                    "prev": prev,
                    "next": nxt,
                }
            )
            translation, rotation = poses[ts]
            ego_poses.append({"token": tok, "timestamp": ts, "rotation": rotation, "translation": translation})

    add(
        CAM_CHANNEL,
        plan.camera_timestamps_us,
        camera_poses,
        cam_cs["token"],
        lambda i: plan.camera_sample_index[i],
        lambda i: i in keyframes,
    )
    add(LIDAR_CHANNEL, plan.sample_timestamps_us, lidar_poses, lidar_cs["token"], lambda i: i, lambda i: True)

    scene = {
        "token": plan.scene_token,
        "log_token": log_token(spec.log_name),
        "nbr_samples": n,
        "first_sample_token": plan.sample_tokens[0],
        "last_sample_token": plan.sample_tokens[-1],
        "name": spec.name,
        "description": spec.description,
    }
    log = {
        "token": log_token(spec.log_name),
        "logfile": spec.log_name,
        "vehicle": spec.vehicle,
        "date_captured": spec.date_captured,
        "location": spec.location,
    }
    gt = {
        "name": spec.name,
        "token": plan.scene_token,
        "split": spec.split,
        "condition": spec.condition,
        "description": spec.description,
        "location": spec.location,
        "log_name": spec.log_name,
        "nbr_samples": n,
        "n_camera_frames": len(plan.camera_timestamps_us),
        "n_camera_keyframes": len(plan.camera_keyframe_index),
        "n_lidar_frames": len(plan.sample_timestamps_us),
        "first_timestamp_us": min(plan.camera_timestamps_us[0], plan.sample_timestamps_us[0]),
        "last_timestamp_us": max(plan.camera_timestamps_us[-1], plan.sample_timestamps_us[-1]),
        "metadata": json.loads(json.dumps(dict(spec.metadata), sort_keys=True)),
    }
    return {
        "location": spec.location,
        "gt": gt,
        "tables": {
            "scene": [scene],
            "log": [log],
            "sample": samples,
            "sample_data": sample_data,
            "ego_pose": ego_poses,
            "calibrated_sensor": [cam_cs, lidar_cs],
        },
    }


def merge_parts(parts: Sequence[Mapping]) -> dict[str, list[dict]]:
    """All 13 tables from scene parts sorted by scene name (B2). Logs shared by scenes are merged
    (they must agree); one map per location lists all its logs (C2.2); tokens must be unique per table."""
    tables: dict[str, list[dict]] = {name: [] for name in TABLE_NAMES}
    logs: dict[str, dict] = {}
    for part in parts:
        for name in SCENE_TABLES:
            if name == "log":
                continue
            tables[name].extend(part["tables"][name])
        for log in part["tables"]["log"]:
            if logs.setdefault(log["token"], log) != log:
                raise ValueError(f"log {log['logfile']} is described differently by two scenes")
    tables["log"] = sorted(logs.values(), key=lambda r: r["logfile"])
    tables["sensor"] = sensor_rows()
    tables["visibility"] = visibility_rows()
    locations = sorted({log["location"] for log in tables["log"]})
    tables["map"] = [
        {
            "category": MAP_CATEGORY,
            "token": map_token(loc),
            "filename": map_filename(map_token(loc)),
            "log_tokens": [log["token"] for log in tables["log"] if log["location"] == loc],
        }
        for loc in locations
    ]
    for name, rows in tables.items():
        tokens = [r["token"] for r in rows]
        if len(set(tokens)) != len(tokens):
            raise ValueError(f"duplicate tokens in table {name}")
    return tables
