"""``promptmono extract nuscenes``: a nuScenes devkit tree -> the frame manifest of the md4all protocol.

Entry point: :func:`run_extract`. Protocol (docs/reference/datasets.md §2; devkit facts docs/reference/raw_formats.md
Part B):

* Database: the official ``nuscenes.nuscenes.NuScenes(version, dataroot)``; splits from
  ``nuscenes.utils.splits.create_splits_scenes()`` (B6): official ``train`` -> split ``train``, official
  ``val`` -> split ``test`` (md4all evaluates on val, §2.1). Scenes in neither list are skipped and
  counted. ``create_splits_logs`` is not used: it raises on partial trees.
* Condition per scene from its description (:func:`condition_from_description`, §2.1 / B6).
* Targets: every CAM_FRONT keyframe of a train or val scene, every condition (night and rain train
  frames feed the CycleGAN and the all-conditions baselines). Neighbours: the keyframe's CAM_FRONT
  ``prev`` / ``next`` sample_data, i.e. the adjacent ~12 Hz sweeps, ~83 ms away (§2.2); they are rows with
  role ``neighbour`` unless they are targets themselves. Pointers that name no row are null, so the
  manifest is self-contained.
* ``md4all_train`` (§2.1): a day-clear train target with both neighbours whose mean ego speed (ego_pose
  translation distance over timestamp difference, to prev and to next, averaged) is >= ``min_speed_mps``
  (real data: 15 129); False for other targets, null for neighbours. When ``skip_corrupt`` dropped a
  neighbour the target also loses the flag (training needs both frames).
* Images: 1600x900 -> ``size`` (576x320) with ``cv2.INTER_AREA``, no crop, stored as JPEG quality 95 with
  4:4:4 chroma (no subsampling), baseline, not optimised (deterministic bytes). A lossless PNG would be
  ~4x larger (about 35 GB instead of ~9 GB for the ~100 k real frames) for a difference below the noise
  of the source JPEGs. (md4all resizes on the fly with Lanczos, §2.4; the pixel-centre geometry is the same.)
* Intrinsics per frame from that frame's own ``calibrated_sensor`` (:func:`scale_intrinsics`). md4all
  instead uses the first CAM_FRONT ``calibrated_sensor`` record for every scene (§2.4 [!]); we do not
  copy that shortcut.
* Poses: ``T_world_cam = global_from_ego(ego_pose of the sample_data) @ ego_from_cam(calibrated_sensor)``
  (B3, B5; camera x right, y down, z forward). ``translation_prev_m`` / ``translation_next_m`` are the
  distances between camera centres, ``speed_mps`` their mean distance over time (weak velocity
  supervision, §2.6).
* GT (test targets only; train keyframes get none: self-supervised training never reads it and it would
  double the LiDAR work): the sample's LIDAR_TOP keyframe projected into CAM_FRONT at full 1600x900 by the
  devkit, stored sparsely, see :mod:`pipeline.data.nuscenes.groundtruth`.

Outputs under ``out`` (built in a temporary directory that replaces ``out`` only on success)::

    frames.parquet                  the manifest (pipeline/data/manifest.py), metadata under "promptmono"
    images/<scene>/<token>.jpg      processed images
    gt/<scene>/<token>.npz          sparse GT depth of the test targets
    summary.json                    counts per split x condition, skips, GT statistics, timing

Everything (``summary.json`` leaves out the run-dependent :data:`TIMING_KEYS`) is byte-identical on a rerun
and for any worker count: each frame is a pure task, rows are sorted, encoders are deterministic.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd
from tqdm import tqdm

from pipeline.config import NuScenesExtractConfig, to_dict
from pipeline.data import manifest, published
from pipeline.data.errors import DataError
from pipeline.data.images import read_bgr
from pipeline.data.nuscenes.conditions import condition_from_description
from pipeline.data.nuscenes.groundtruth import (
    RecordTables,
    encode_sparse_depth,
    project_lidar,
    projection_records,
    rasterise_nearest,
)
from pipeline.geometry.transforms import quat_wxyz_to_matrix
from pipeline.utils.atomic import atomic_directory, atomic_write_text
from pipeline.utils.workers import map_unordered

# --------------------------------------------------------------------------------------------------
# Constants
# --------------------------------------------------------------------------------------------------

DATASET = "nuscenes"
CAM_CHANNEL = "CAM_FRONT"  # md4all: DATASET.ORIENTATIONS = ['front'] (§2.1)
LIDAR_CHANNEL = "LIDAR_TOP"
#: official split list -> manifest split (md4all's "test" is the official val, §2.1)
SPLIT_OF_OFFICIAL = {"train": "train", "val": "test"}
MD4ALL_TRAIN_CONDITION = "day-clear"  # md4all WEATHER.TRAIN = ['day-clear'] (§2.1)

MANIFEST_FILE = "frames.parquet"
SUMMARY_FILE = "summary.json"
IMAGE_DIR = "images"
GT_DIR = "gt"
IMAGE_EXT = ".jpg"
GT_EXT = ".npz"
JPEG_QUALITY = 95
JPEG_PARAMS = (
    cv2.IMWRITE_JPEG_QUALITY,
    JPEG_QUALITY,
    cv2.IMWRITE_JPEG_PROGRESSIVE,
    0,
    cv2.IMWRITE_JPEG_OPTIMIZE,
    0,
    cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
    cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444,
)
IMAGE_FORMAT = f"JPEG quality {JPEG_QUALITY}, 4:4:4, resized with cv2.INTER_AREA, no crop"
US_PER_S = 1_000_000
TASK_CHUNKSIZE = 4
#: summary.json keys that depend on the run (timing, worker count); everything else is reproducible
TIMING_KEYS = ("seconds", "frames_per_second", "workers")


# --------------------------------------------------------------------------------------------------
# Small pure helpers
# --------------------------------------------------------------------------------------------------


def scale_intrinsics(
    k: Sequence[Sequence[float]], src_size: tuple[int, int], dst_size: tuple[int, int]
) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` of a ``src_size`` -> ``dst_size`` (width, height) resize, no crop (§2.4).

    Pixel centres are at integers in both images, the convention ``cv2.resize`` uses: source pixel
    centre ``x`` maps to ``(x + 0.5) s - 0.5``, so ``cx' = (cx + 0.5) sx - 0.5`` and ``fx' = fx sx``."""
    sx = dst_size[0] / src_size[0]
    sy = dst_size[1] / src_size[1]
    k = np.asarray(k, dtype=np.float64)
    return (
        float(k[0, 0] * sx),
        float(k[1, 1] * sy),
        float((k[0, 2] + 0.5) * sx - 0.5),
        float((k[1, 2] + 0.5) * sy - 0.5),
    )


def rigid(rotation_wxyz: Sequence[float], translation: Sequence[float]) -> np.ndarray:
    """4x4 ``[R t; 0 1]`` of a nuScenes record (quaternion w, x, y, z; docs/reference/raw_formats.md §B3)."""
    t = np.eye(4)
    t[:3, :3] = quat_wxyz_to_matrix(rotation_wxyz)
    t[:3, 3] = translation
    return t


def camera_to_world(ego_pose: Mapping[str, Any], calibrated_sensor: Mapping[str, Any]) -> np.ndarray:
    """``T_world_cam = global_from_ego @ ego_from_cam`` (docs/reference/raw_formats.md §B3, B5 steps 3-4 inverted)."""
    return rigid(ego_pose["rotation"], ego_pose["translation"]) @ rigid(
        calibrated_sensor["rotation"], calibrated_sensor["translation"]
    )


def mean_speed(position: np.ndarray, timestamp_us: int, neighbours: Iterable[tuple[np.ndarray, int]]) -> float | None:
    """Mean of ``|p - p_n| / |t - t_n|`` over the neighbours (m/s); None without neighbours (§2.1, §2.6)."""
    speeds = [
        float(np.linalg.norm(np.asarray(position) - np.asarray(p)) / (abs(timestamp_us - t) / US_PER_S))
        for p, t in neighbours
        if t != timestamp_us  # a duplicated timestamp gives no speed
    ]
    return sum(speeds) / len(speeds) if speeds else None


def image_relpath(scene: str, token: str) -> str:
    return f"{IMAGE_DIR}/{scene}/{token}{IMAGE_EXT}"


def gt_relpath(scene: str, token: str) -> str:
    return f"{GT_DIR}/{scene}/{token}{GT_EXT}"


# --------------------------------------------------------------------------------------------------
# Planning: which CAM_FRONT sample_data become rows (pure functions of the loaded tables)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Frame:
    """One CAM_FRONT sample_data the manifest may hold (raw pointers, before skipping)."""

    token: str
    scene: str
    split: str  # manifest split: 'train' | 'test'
    condition: str
    timestamp_us: int
    filename: str  # relative to the dataroot
    raw_size: tuple[int, int]  # sample_data width, height
    camera_intrinsic: tuple[tuple[float, ...], ...]
    T_world_cam: np.ndarray
    ego_translation: tuple[float, float, float]  # ego_pose translation (md4all's static filter)
    prev: str | None  # raw CAM_FRONT prev / next sample_data tokens
    next: str | None
    target: bool
    lidar_token: str | None  # the sample's LIDAR_TOP keyframe (targets)


def _table_path(nusc, table: str) -> Path:
    return Path(nusc.dataroot) / nusc.version / f"{table}.json"


def _numbers(nusc, table: str, record: Mapping[str, Any], field_name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``record[field_name]`` as a finite float array of ``shape``; DataError naming the table file and token."""
    where = f"{_table_path(nusc, table)}: record {record.get('token', '?')}"
    if field_name not in record:
        raise DataError(f"{where}: expected a '{field_name}' field, got none")
    try:
        value = np.asarray(record[field_name], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{where}: expected '{field_name}' as numbers of shape {list(shape)}, "
                        f"got {record[field_name]!r:.80}") from None
    if value.shape != shape or not np.isfinite(value).all():
        raise DataError(f"{where}: expected '{field_name}' as finite numbers of shape {list(shape)}, "
                        f"got {record[field_name]!r:.80}")
    return value


def checked_records(nusc, sd: Mapping[str, Any]) -> tuple[dict, dict]:
    """The calibrated_sensor and ego_pose records of a sample_data record, with every field make_frame reads
    validated (docs/reference/raw_formats.md §B3): unit-normable rotations, finite translations, a camera matrix with
    positive focal lengths, a positive image size, an integer timestamp."""
    where = f"{_table_path(nusc, 'sample_data')}: record {sd.get('token', '?')}"
    for key in ("calibrated_sensor_token", "ego_pose_token", "timestamp", "filename", "width", "height"):
        if key not in sd:
            raise DataError(f"{where}: expected a '{key}' field, got none")
    if not isinstance(sd["timestamp"], int) or isinstance(sd["timestamp"], bool):
        raise DataError(f"{where}: expected an integer 'timestamp' (microseconds), got {sd['timestamp']!r}")
    if not all(isinstance(sd[k], int) and sd[k] > 0 for k in ("width", "height")):
        raise DataError(f"{where}: expected a positive integer width and height, got {sd['width']!r}, {sd['height']!r}")
    records = {}
    for table, key in (("calibrated_sensor", "calibrated_sensor_token"), ("ego_pose", "ego_pose_token")):
        try:
            records[table] = nusc.get(table, sd[key])
        except KeyError:
            raise DataError(f"{_table_path(nusc, table)}: expected the record {sd[key]} (named by sample_data "
                            f"{sd.get('token', '?')}), got no such token") from None
        rotation = _numbers(nusc, table, records[table], "rotation", (4,))
        if not 0.5 < np.linalg.norm(rotation) < 2.0:
            raise DataError(f"{_table_path(nusc, table)}: record {records[table].get('token', '?')}: expected a "
                            f"unit quaternion 'rotation' (w, x, y, z), got norm {np.linalg.norm(rotation):.3g}")
        _numbers(nusc, table, records[table], "translation", (3,))
    k = _numbers(nusc, "calibrated_sensor", records["calibrated_sensor"], "camera_intrinsic", (3, 3))
    if not (k[0, 0] > 0 and k[1, 1] > 0 and k[2, 2] == 1):
        raise DataError(f"{_table_path(nusc, 'calibrated_sensor')}: record {records['calibrated_sensor'].get('token')}"
                        f": expected a camera matrix with fx, fy > 0 and K[2][2] = 1, got {k.tolist()}")
    return records["calibrated_sensor"], records["ego_pose"]


def make_frame(nusc, token: str, scene: str, split: str, condition: str, target: bool, lidar: str | None) -> Frame:
    try:
        sd = nusc.get("sample_data", token)
    except KeyError:
        raise DataError(f"{_table_path(nusc, 'sample_data')}: expected the record {token} (scene {scene}), "
                        "got no such token") from None
    cs, ep = checked_records(nusc, sd)
    return Frame(
        token=token,
        scene=scene,
        split=split,
        condition=condition,
        timestamp_us=int(sd["timestamp"]),
        filename=sd["filename"],
        raw_size=(int(sd["width"]), int(sd["height"])),
        camera_intrinsic=tuple(tuple(float(x) for x in row) for row in cs["camera_intrinsic"]),
        T_world_cam=camera_to_world(ep, cs),
        ego_translation=tuple(float(x) for x in ep["translation"]),
        prev=sd["prev"] or None,
        next=sd["next"] or None,
        target=target,
        lidar_token=lidar,
    )


def plan_scene(nusc, scene: Mapping[str, Any], split: str) -> list[Frame]:
    """Targets (CAM_FRONT keyframes, in sample order) and their prev/next sweeps of one scene."""
    condition = condition_from_description(scene["description"])
    keyframes: list[tuple[str, str | None]] = []
    token = scene["first_sample_token"]
    seen: set[str] = set()
    while token:
        if token in seen:
            raise DataError(f"{_table_path(nusc, 'sample')}: expected the samples of scene {scene['name']} to form a "
                            f"chain, got a loop at sample {token}")
        seen.add(token)
        try:
            sample = nusc.get("sample", token)
        except KeyError:
            raise DataError(f"{_table_path(nusc, 'sample')}: expected sample {token} (scene {scene['name']}), got no "
                            "such token") from None
        if CAM_CHANNEL in sample["data"]:
            keyframes.append((sample["data"][CAM_CHANNEL], sample["data"].get(LIDAR_CHANNEL)))
        token = sample["next"]
    frames = {cam: make_frame(nusc, cam, scene["name"], split, condition, True, lidar) for cam, lidar in keyframes}
    times = [frames[cam].timestamp_us for cam, _ in keyframes]
    if any(b <= a for a, b in zip(times, times[1:])):
        raise DataError(f"{_table_path(nusc, 'sample_data')}: expected the {CAM_CHANNEL} keyframes of scene "
                        f"{scene['name']} in increasing time along the sample chain, got them out of order")
    for cam, _ in keyframes:
        for nb in (frames[cam].prev, frames[cam].next):
            if nb and nb not in frames:
                frames[nb] = make_frame(nusc, nb, scene["name"], split, condition, False, None)
    return sorted(frames.values(), key=lambda f: (f.timestamp_us, f.token))


def plan_frames(nusc, official_splits: Mapping[str, Sequence[str]]) -> tuple[list[Frame], list[str]]:
    """``(frames sorted by scene then time, names of skipped scenes)``: scenes of the official train and
    val lists are planned, all others (e.g. test-split scenes) skipped (B6)."""
    membership = {name: SPLIT_OF_OFFICIAL[s] for s in SPLIT_OF_OFFICIAL for name in official_splits[s]}
    frames: list[Frame] = []
    skipped: list[str] = []
    for scene in sorted(nusc.scene, key=lambda s: s["name"]):
        split = membership.get(scene["name"])
        if split is None:
            skipped.append(scene["name"])
            continue
        frames += plan_scene(nusc, scene, split)
    return frames, skipped


def is_md4all_train(frame: Frame, frames: Mapping[str, Frame], rows: set[str], min_speed_mps: float) -> bool:
    """md4all's depth-training subset (§2.1): day-clear train target with both CAM_FRONT neighbours (and both
    kept as rows) whose mean ego speed >= ``min_speed_mps``."""
    if not (frame.target and frame.split == "train" and frame.condition == MD4ALL_TRAIN_CONDITION):
        return False
    if not (frame.prev in rows and frame.next in rows):
        return False
    neighbours = [(frames[t].ego_translation, frames[t].timestamp_us) for t in (frame.prev, frame.next)]
    return mean_speed(np.asarray(frame.ego_translation), frame.timestamp_us, neighbours) >= min_speed_mps


def kept_rows(frames: Sequence[Frame], failed: set[str]) -> set[str]:
    """Tokens that become rows: the targets that did not fail and their neighbours that did not fail."""
    rows = {f.token for f in frames if f.target and f.token not in failed}
    by_token = {f.token: f for f in frames}
    for token in list(rows):
        for nb in (by_token[token].prev, by_token[token].next):
            if nb and nb in by_token and nb not in failed:
                rows.add(nb)
    return rows


def frame_table(frames: Sequence[Frame], rows: set[str], cfg: NuScenesExtractConfig) -> pd.DataFrame:
    """The manifest rows (FRAME_SCHEMA columns) of the kept frames, sorted by scene then time."""
    by_token = {f.token: f for f in frames}
    records = []
    for f in frames:
        if f.token not in rows:
            continue
        prev_id = f.prev if f.prev in rows else None
        next_id = f.next if f.next in rows else None
        centre = f.T_world_cam[:3, 3]
        dist = {
            name: float(np.linalg.norm(centre - by_token[t].T_world_cam[:3, 3])) if t else None
            for name, t in (("prev", prev_id), ("next", next_id))
        }
        neighbours = [(by_token[t].T_world_cam[:3, 3], by_token[t].timestamp_us) for t in (prev_id, next_id) if t]
        speed = mean_speed(centre, f.timestamp_us, neighbours)
        fx, fy, cx, cy = scale_intrinsics(f.camera_intrinsic, f.raw_size, cfg.size)
        records.append(
            {
                "dataset": DATASET,
                "sequence": f.scene,
                "condition": f.condition,
                "split": f.split,
                "frame_id": f.token,
                "timestamp_us": f.timestamp_us,
                "chunk": None,
                "role": "target" if f.target else "neighbour",
                "image": image_relpath(f.scene, f.token),
                "prev_id": prev_id,
                "next_id": next_id,
                "fx": fx,
                "fy": fy,
                "cx": cx,
                "cy": cy,
                "width": cfg.size[0],
                "height": cfg.size[1],
                "gt_depth": gt_relpath(f.scene, f.token) if wants_gt(f) else None,
                "T_world_cam": manifest.pose_column(f.T_world_cam[None])[0],
                "translation_prev_m": dist["prev"],
                "translation_next_m": dist["next"],
                "speed_mps": speed,
                "md4all_train": is_md4all_train(f, by_token, rows, cfg.min_speed_mps) if f.target else None,
            }
        )
    df = pd.DataFrame.from_records(records, columns=list(manifest.FRAME_COLUMNS))
    df["timestamp_us"] = df["timestamp_us"].astype("int64")
    df["chunk"] = df["chunk"].astype("Int64")
    df["md4all_train"] = df["md4all_train"].astype("boolean")
    for col in ("translation_prev_m", "translation_next_m", "speed_mps"):
        df[col] = df[col].astype("float64")
    return df


def wants_gt(frame: Frame) -> bool:
    """GT is made for test targets only (module docstring)."""
    return frame.target and frame.split == "test"


# --------------------------------------------------------------------------------------------------
# Per-frame work (runs in worker processes)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GtTask:
    records: RecordTables
    lidar_token: str
    camera_token: str
    min_dist: float
    dst: str


@dataclass(frozen=True)
class FrameTask:
    token: str
    src: str
    raw_size: tuple[int, int]
    out_size: tuple[int, int]
    dst: str
    gt: GtTask | None


@dataclass(frozen=True)
class FrameResult:
    token: str
    error: str | None = None  # a DataError message "<path>: expected ..., got ..."
    gt_points: int = 0


def read_camera_image(path: Path, expected_size: tuple[int, int]) -> np.ndarray:
    """BGR uint8 image of a CAM_FRONT JPEG; DataError naming the file if missing, undecodable or of
    another size than its sample_data record says."""
    image = read_bgr(path, "CAM_FRONT JPEG image")
    size = (image.shape[1], image.shape[0])
    if size != tuple(expected_size):
        want = f"{expected_size[0]}x{expected_size[1]}"
        raise DataError(f"{path}: expected {want} pixels (its sample_data record), got {size[0]}x{size[1]}")
    return image


def encode_image(image_bgr: np.ndarray, size: tuple[int, int]) -> bytes:
    """Resize (INTER_AREA, no crop) and JPEG-encode with the fixed parameters of the module docstring."""
    small = cv2.resize(image_bgr, tuple(size), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(IMAGE_EXT, small, list(JPEG_PARAMS))
    if not ok:  # pragma: no cover - cv2 failure
        raise RuntimeError("cv2 failed to encode a JPEG")
    return buf.tobytes()


def sparse_gt(task: GtTask, raw_size: tuple[int, int]) -> tuple[bytes, int]:
    """``(npz bytes, points kept)`` of one test keyframe's LiDAR GT."""
    u, v, depth, size = project_lidar(task.records, task.lidar_token, task.camera_token, task.min_dist)
    if size != tuple(raw_size):  # pragma: no cover - the image was already checked against the record
        raise DataError(f"{task.records.dataroot}: expected the camera image at {raw_size}, got {size}")
    u16, v16, z = rasterise_nearest(u, v, depth, *size)
    return encode_sparse_depth(u16, v16, z, *size), int(z.size)


def process_frame(task: FrameTask) -> FrameResult:
    """Decode, resize and write one image (and its GT); nothing is written if any input is bad."""
    try:
        image = read_camera_image(Path(task.src), task.raw_size)
        gt = sparse_gt(task.gt, task.raw_size) if task.gt is not None else None
    except DataError as e:
        return FrameResult(task.token, error=str(e))
    write_bytes(Path(task.dst), encode_image(image, task.out_size))
    if gt is not None:
        write_bytes(Path(task.gt.dst), gt[0])
    return FrameResult(task.token, gt_points=gt[1] if gt else 0)


def write_bytes(path: Path, data: bytes) -> None:
    """Plain write: every file lives in the temporary output directory, which is swapped in atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


def _init_worker() -> None:
    cv2.setNumThreads(1)
    os.environ["OMP_NUM_THREADS"] = "1"


def run_tasks(tasks: Sequence[FrameTask], workers: int, progress: bool) -> dict[str, FrameResult]:
    """Run the frame tasks (in this process for ``workers <= 1``) and return results by token."""
    results: dict[str, FrameResult] = {}
    with tqdm(total=len(tasks), desc="extract nuscenes", unit="frame", disable=not progress) as bar:
        if workers > 1 and len(tasks) > 1:
            for result in map_unordered(process_frame, tasks, min(workers, len(tasks)), what="nuScenes extraction",
                                        initializer=_init_worker, chunksize=TASK_CHUNKSIZE):
                results[result.token] = result
                bar.update()
        else:
            for task in tasks:
                results[task.token] = process_frame(task)
                bar.update()
    return results


# --------------------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------------------


def load_nuscenes(root: Path, version: str):
    """The official ``NuScenes`` database (docs/reference/raw_formats.md §B2); DataError naming the path if it cannot
    load."""
    from nuscenes.nuscenes import NuScenes  # lazy: importing the devkit takes ~1 s

    table_root = root / version
    if not table_root.is_dir():
        found = sorted(p.name for p in root.iterdir() if (p / "scene.json").is_file()) if root.is_dir() else []
        listing = ", ".join(found) if found else "none"
        raise DataError(
            f"{table_root}: expected a nuScenes version folder (version folders under {root}: {listing}), got none"
        )
    check_map_masks(root, table_root)
    try:
        return NuScenes(version=version, dataroot=str(root), verbose=False)
    except FileNotFoundError as e:
        raise DataError(f"{e.filename}: expected a nuScenes table (docs/reference/raw_formats.md §B2), "
                        "got no file") from None
    except json.JSONDecodeError:
        raise DataError(_first_invalid_table(table_root)) from None
    except (KeyError, TypeError, ValueError, IndexError) as e:
        # the devkit indexes the tables on load: a record without a field it needs, or of the wrong type
        raise DataError(f"{table_root}: expected the nuScenes tables of docs/reference/raw_formats.md §B2, "
                        f"got a record the devkit cannot index ({type(e).__name__}: {e})") from None


def check_map_masks(root: Path, table_root: Path) -> None:
    """The devkit opens every ``map.json`` mask PNG on load and asserts it exists (a traceback); say which are
    missing instead (they come with the metadata archive: docs/reference/raw_formats.md §B1)."""
    path = table_root / "map.json"
    if not path.is_file():
        return
    try:
        records = json.loads(path.read_text())
        names = [r["filename"] for r in records]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as e:
        raise DataError(f"{path}: expected the map table (records with a filename), got {type(e).__name__}: "
                        f"{e}") from None
    missing = [n for n in names if not (root / n).is_file()]
    if missing:
        raise DataError(f"{root / missing[0]}: expected the map masks of {path.name} ({len(missing)} of "
                        f"{len(names)} missing; they ship with the metadata archive), got no file")


def _first_invalid_table(table_root: Path) -> str:
    """The message for the first table of ``table_root`` that is not valid JSON (only on the error path: real
    tables are large)."""
    for path in sorted(table_root.glob("*.json")):
        try:
            json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            return f"{path}: expected a JSON table (docs/reference/raw_formats.md §B2), got invalid JSON ({e})"
    return f"{table_root}: expected JSON tables (docs/reference/raw_formats.md §B2), got one the devkit cannot parse"


def make_tasks(nusc, frames: Sequence[Frame], root: Path, out: Path, cfg: NuScenesExtractConfig) -> list[FrameTask]:
    tasks = []
    for f in frames:
        gt = None
        if wants_gt(f):
            if f.lidar_token is None:
                raise DataError(f"{root / f.filename}: expected a {LIDAR_CHANNEL} keyframe in its sample, got none")
            gt = GtTask(
                projection_records(nusc, f.lidar_token, f.token),
                f.lidar_token,
                f.token,
                cfg.lidar_min_dist_m,
                str(out / gt_relpath(f.scene, f.token)),
            )
        dst = str(out / image_relpath(f.scene, f.token))
        tasks.append(FrameTask(f.token, str(root / f.filename), f.raw_size, cfg.size, dst, gt))
    return tasks


#: the published split sizes the counts are compared with (pipeline.data.published)
PUBLISHED_PROTOCOL = "nuscenes_md4all"
#: names of missing blobs shown per sensor folder in the error
MISSING_SHOWN = 3


def blob_group(path: Path, root: Path) -> str:
    """The archive folder a blob belongs to: ``samples/CAM_FRONT``, ``sweeps/CAM_FRONT``, ``samples/LIDAR_TOP``."""
    parts = Path(path).relative_to(root).parts
    return "/".join(parts[:2]) if len(parts) > 2 else str(Path(*parts[:-1]) or ".")


def missing_blobs(nusc, tasks: Sequence[FrameTask], root: Path) -> dict[str, Path]:
    """Frame token -> the first of its files (CAM_FRONT image, then the LIDAR_TOP sweep of a GT keyframe) that
    is not on disk: checked before any frame work, so a partial download fails in seconds, not at the end."""
    missing: dict[str, Path] = {}
    for task in tasks:
        files = [Path(task.src)]
        if task.gt is not None:
            files.append(root / nusc.get("sample_data", task.gt.lidar_token)["filename"])
        for f in files:
            if not f.is_file():
                missing[task.token] = f
                break
    return missing


def missing_blobs_message(root: Path, tasks: Sequence[FrameTask], missing: Mapping[str, Path]) -> str:
    """One line: how many frames lack a file, grouped by sensor folder with the first few names, and what to do."""
    groups: dict[str, list[Path]] = {}
    for path in missing.values():
        groups.setdefault(blob_group(path, root), []).append(path)
    listed = "; ".join(
        f"{group} {len(paths)} (first: {', '.join(p.name for p in sorted(paths)[:MISSING_SHOWN])})"
        for group, paths in sorted(groups.items())
    )
    return (f"{root}: expected the files the tables list for all {len(tasks)} frames, got {len(missing)} frames "
            f"with a missing file: {listed}; download those archives (docs/real_data.md) or drop these frames with "
            f"--skip-corrupt (DVC: -S extract.nuscenes.skip_corrupt=true), which lists them in summary.json")


def count_table(df: pd.DataFrame) -> dict[str, dict[str, dict[str, int]]]:
    """``{split: {condition: {targets, neighbours, md4all_train}}}`` with zeros for empty cells."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for split in manifest.SPLITS:
        out[split] = {}
        for condition in manifest.CONDITIONS:
            cell = df[(df["split"] == split) & (df["condition"] == condition)]
            out[split][condition] = {
                "targets": int((cell["role"] == "target").sum()),
                "neighbours": int((cell["role"] == "neighbour").sum()),
                "md4all_train": int(cell["md4all_train"].fillna(False).sum()),
            }
    return out


def root_fingerprint(root: Path, version: str, df: pd.DataFrame, frames: Sequence[Frame], nusc) -> str:
    """manifest.fingerprint over the names and sizes of the files read (images of the rows, LiDAR of the GT
    rows) and the content of the version's JSON tables."""
    by_token = {f.token: f for f in frames}
    files = [root / by_token[t].filename for t in df["frame_id"]]
    files += [
        root / nusc.get("sample_data", by_token[t].lidar_token)["filename"]
        for t in df.loc[df["gt_depth"].notna(), "frame_id"]
    ]
    return manifest.fingerprint(root, files, sorted((root / version).glob("*.json")))


def run_extract(
    cfg: NuScenesExtractConfig,
    root: Path,
    out: Path,
    workers: int,
    skip_corrupt: bool = False,
    progress: bool = True,
    params_used: dict | None = None,
) -> dict:
    """Extract the md4all-protocol manifest of the nuScenes tree ``root`` into ``out`` (module docstring).

    Bad input (unknown version, a missing or undecodable CAM_FRONT image, a truncated LIDAR_TOP file) raises
    :class:`DataError` naming the file and leaves ``out`` untouched; with ``skip_corrupt`` such frames are
    dropped and listed in ``summary['skipped']`` instead. Returns the summary (also ``out/summary.json``).
    ``params_used`` is stored in the manifest metadata (default: ``cfg`` without ``root`` and ``workers``,
    which cannot change a byte of the output)."""
    from nuscenes.utils.splits import create_splits_scenes  # lazy: importing the devkit takes ~1 s

    start = time.perf_counter()
    root, out = Path(root), Path(out)
    nusc = load_nuscenes(root, cfg.version)
    frames, skipped_scenes = plan_frames(nusc, create_splits_scenes())
    if params_used is None:
        params_used = {k: v for k, v in to_dict(cfg).items() if k not in ("root", "workers", "skip_corrupt")}
    with atomic_directory(out) as tmp:
        tasks = make_tasks(nusc, frames, root, tmp, cfg)
        missing = missing_blobs(nusc, tasks, root)
        if missing and not skip_corrupt:
            raise DataError(missing_blobs_message(root, tasks, missing))
        results = run_tasks([t for t in tasks if t.token not in missing], workers, progress)
        for token, path in missing.items():
            results[token] = FrameResult(token, error=f"{path}: expected the {blob_group(path, root)} file its "
                                                      "sample_data record lists, got no such file")
        failures = [results[t.token] for t in tasks if results[t.token].error]
        if failures and not skip_corrupt:
            raise DataError(failures[0].error)
        failed = {r.token for r in failures}
        rows = kept_rows(frames, failed)
        for task in tasks:  # images of neighbours whose every target was dropped
            if task.token not in rows and task.token not in failed:
                Path(task.dst).unlink()
        df = frame_table(frames, rows, cfg)
        counts = count_table(df)
        md4all_size = int(df["md4all_train"].fillna(False).sum())
        extracted = {("test", c): v["targets"] for c, v in counts["test"].items()} | {("train", "md4all"): md4all_size}
        count_checks = published.count_report(PUBLISHED_PROTOCOL, published.compare_counts(PUBLISHED_PROTOCOL,
                                                                                            extracted))
        metadata = {
            "dataset": DATASET,
            "version": cfg.version,
            "root_fingerprint": root_fingerprint(root, cfg.version, df, frames, nusc),
            "params_used": params_used,
            "md4all_train_size": md4all_size,
            "published_counts": count_checks,
            "image_format": IMAGE_FORMAT,
            "gt": "LIDAR_TOP keyframe via devkit map_pointcloud_to_image, nearest point per rint pixel, 1600x900",
        }
        manifest.write_frames(tmp / MANIFEST_FILE, df, metadata)
        by_token = {f.token: f for f in frames}
        gt_tokens = df.loc[df["gt_depth"].notna(), "frame_id"]
        gt_points = [results[t].gt_points for t in gt_tokens]
        coverage = [results[t].gt_points / float(np.prod(by_token[t].raw_size)) for t in gt_tokens]
        seconds = time.perf_counter() - start
        summary = {
            "dataset": DATASET,
            "version": cfg.version,
            "frames": int(len(df)),
            "md4all_train": md4all_size,
            "counts": counts,
            "published_counts": count_checks,
            "scenes": {
                "used": int(df["sequence"].nunique()),
                "skipped": len(skipped_scenes),
                "skipped_names": skipped_scenes,
            },
            "skipped": [
                {"frame_id": r.token, "file": r.error.split(": expected", 1)[0], "error": r.error} for r in failures
            ],
            "gt": {
                "frames": len(gt_points),
                "points_mean": float(np.mean(gt_points)) if gt_points else 0.0,
                "coverage_mean": float(np.mean(coverage)) if coverage else 0.0,  # fraction of pixels with GT
            },
            # run-dependent (TIMING_KEYS): returned for the stage metrics, not written into the output
            "seconds": round(seconds, 3),
            "frames_per_second": round(len(tasks) / seconds, 3) if seconds > 0 else None,
            "workers": workers,
        }
        # the file is part of the cached output: only what a rerun reproduces (timings go to the stage metrics)
        reproducible = {k: v for k, v in summary.items() if k not in TIMING_KEYS}
        atomic_write_text(tmp / SUMMARY_FILE, json.dumps(reproducible, indent=2, sort_keys=True) + "\n")
    return summary
