"""``promptmono extract robotcar``: raw RobotCar runs -> processed images, test GT and ``frames.parquet``.

Entry point: :func:`run_extract`. Everything is built inside ``atomic_directory(out)``, so a failure leaves
no half-written output, and the result does not depend on the worker count (each file is a pure function
of its inputs; rows are sorted). Layout of ``out``:

* ``frames.parquet``: the manifest (:mod:`pipeline.data.manifest`), one row per train target, train
  neighbour and test frame (selection rules in :mod:`pipeline.data.robotcar.splits`);
* ``images/<run>/<t>.png``: 8-bit RGB, the raw GBRG mosaic demosaiced (OpenCV bilinear, formats.md A4),
  undistorted with the model's LUT (one bilinear remap, formats.md A5), cropped to the setting's
  ``(x0, y0, w, h)`` of the undistorted 1280x960 image and resized (``INTER_AREA``) to its size
  (datasets.md §1.5-1.6). The crop and the integer part of the downscale are composed into the LUT once
  (:func:`crop_maps`), so each frame is remapped only at the resolution it needs; intrinsics in
  :mod:`pipeline.data.robotcar.intrinsics`;
* ``gt/<run>/<t>.png``: test GT depth, 16-bit ``depth * 256`` at 1280x960 (:mod:`.groundtruth`);
* ``summary.json``: counts, drops, skipped files; the returned summary (the stage metrics) adds ``seconds`` /
  ``frames_per_second`` / ``workers`` (:data:`TIMING_KEYS`, the only part that differs between identical runs,
  kept out of the file so a rerun reproduces the output's hash).

Poses (``T_world_cam``, camera = the stereo/left **image** frame: x right, y down, z forward): vehicle
poses from ``cfg.motion_source``, times ``G_camera_image`` of the model (stereo = vehicle frame,
formats.md A5/A6). World frame: VO: the vehicle frame of the first ``vo.csv`` destination frame (SDK
chaining, formats.md A8); INS: local NED axes with the origin moved to the first ``ins.csv`` position
(``T_ned_vehicle = T_ned_ins @ inv(G_vehicle_ins)``), which keeps the numbers small. Frames outside the
pose source's time span have no pose: they are not used for training and test rows get a null pose.

Bad input raises :class:`~pipeline.data.errors.DataError` (one line naming the file and what was
expected). With ``skip_corrupt`` an undecodable PNG (the frame is dropped, and train sequences are
rebuilt without it) or a truncated laser scan (left out of the GT accumulation) is recorded in
``summary.json["skipped"]`` instead. Frames listed in ``stereo.timestamps`` whose PNG is absent (a chunk
that was not downloaded, formats.md A2) are skipped and counted.
"""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np
import pandas as pd
from tqdm import tqdm

from pipeline.config import ConfigError, CropSetting, RobotCarExtractConfig, to_dict
from pipeline.data import depth_png, manifest, published
from pipeline.data.errors import DataError, truncated_image
from pipeline.data.robotcar import adds_release, raw, splits
from pipeline.data.robotcar import groundtruth as gtm
from pipeline.data.robotcar.intrinsics import (
    UNDISTORTED_HEIGHT,
    UNDISTORTED_WIDTH,
    Intrinsics,
    model_intrinsics,
    processed_intrinsics,
)
from pipeline.utils.atomic import atomic_directory, atomic_write_text
from pipeline.utils.hashing import sha256_file
from pipeline.utils.workers import map_unordered

DATASET = "robotcar"
CAMERA_MODEL_NAME = "stereo_wide_left"  # the model of stereo/left (formats.md A5)
IMAGE_DIR = Path("stereo") / "left"
STEREO_TIMESTAMPS = "stereo.timestamps"
LMS_DIR = "lms_front"
LMS_TIMESTAMPS = "lms_front.timestamps"
INS_FILE = Path("gps") / "ins.csv"
VO_FILE = Path("vo") / "vo.csv"
EXTRINSICS_DIR = "extrinsics"
MODELS_DIR = "models"
FRAMES_FILE = "frames.parquet"
SUMMARY_FILE = "summary.json"
#: Processed-image PNG parameters: none, i.e. OpenCV's speed-tuned default (zlib level 1, RLE strategy and
#: the SUB filter only). Measured on 512x256 frames: ~1.5x faster than an explicit level 1 (which turns on
#: libpng's adaptive filtering) and 2.3x faster than level 3, for files 8 % larger than level 3. Lossless,
#: and fixed, so the bytes depend only on the pixels (and the bundled libpng/zlib).
IMAGE_PNG_PARAMS: tuple[int, ...] = ()
#: Pixel centres are at integers; a pixel spans [i - 0.5, i + 0.5).
PIXEL_CENTRE = 0.5
#: False: remap at an integer multiple of the output size, then an exact box average (crop_maps).
EXACT_RESAMPLING = False
#: Tasks handed to a worker at a time (small: GT tasks are ~50x longer than image tasks).
POOL_CHUNKSIZE = 4
#: Summary keys that depend on the machine, not on the inputs.
TIMING_KEYS = ("seconds", "frames_per_second", "workers")

_STATE: dict[str, Any] = {}  # worker state: crop maps, output size, skip_corrupt


# ---------------------------------------------------------------------------------------------------------
# Image processing (runs in the workers)
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CropMaps:
    """Where to sample the raw (demosaiced) image for every pixel of the remap output, as OpenCV
    fixed-point maps (``cv2.convertMaps`` ``CV_16SC2``; ``cv2.remap`` quantises float maps to the same
    1/32 px internally, so converting once only saves work). ``size`` is the final (width, height); the
    remap output (the maps' shape) is ``size`` times the integer factors of :func:`resample_factors`."""

    xy: np.ndarray
    frac: np.ndarray
    size: tuple[int, int]


def resample_factors(setting: CropSetting) -> tuple[int, int]:
    """``(floor(w / out_w), floor(h / out_h))``, at least 1: the integer part of the downscale."""
    _, _, w, h = setting.crop
    out_w, out_h = setting.size
    return max(1, w // out_w), max(1, h // out_h)


def _bilinear_grid(lut: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of a 2-D array at the grid ``ys x xs`` (float64; exact at integer positions)."""
    lut = np.asarray(lut, dtype=np.float64)

    def axis(p: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        i0 = np.clip(np.floor(p).astype(np.int64), 0, n - 2)
        return i0, p - i0

    ix, fx = axis(xs, lut.shape[1])
    iy, fy = axis(ys, lut.shape[0])
    top = lut[iy][:, ix] * (1 - fx) + lut[iy][:, ix + 1] * fx
    bottom = lut[iy + 1][:, ix] * (1 - fx) + lut[iy + 1][:, ix + 1] * fx
    return top * (1 - fy)[:, None] + bottom * fy[:, None]


def crop_maps(map_x: np.ndarray, map_y: np.ndarray, setting: CropSetting, exact: bool = False) -> CropMaps:
    """Compose the crop (and the integer part of the downscale) into the LUT, once per extraction.

    ``exact=True``: the LUT rows/columns of the crop; the frame is remapped at full crop resolution and
    then ``INTER_AREA``-resized to the size (the literal "undistort -> crop -> resize" of datasets.md §1.5).

    Default (``exact=False``, what the extractor uses, :data:`EXACT_RESAMPLING`): the LUT is sampled
    (bilinearly, it is smooth) at the pixel centres of an intermediate grid of ``f x`` the output size,
    ``f`` = :func:`resample_factors`, so the remap produces only that grid and the ``INTER_AREA`` step is an
    exact ``f x f`` box average. The pixel-centre geometry (hence the intrinsics) is the same; when the
    crop is an integer multiple of the size (``Mstar``: 1152x640 -> 576x320) the output is bit-identical to
    the exact path, otherwise (``M``: 2.5x) it differs by ~0.3 grey levels on average, and the remap +
    resize cost drops by half (bench/extract_throughput.py).
    """
    x0, y0, w, h = setting.crop
    out_w, out_h = setting.size
    if exact:
        mx = map_x[y0 : y0 + h, x0 : x0 + w]
        my = map_y[y0 : y0 + h, x0 : x0 + w]
    else:
        fx, fy = resample_factors(setting)
        iw, ih = out_w * fx, out_h * fy
        xs = x0 + (np.arange(iw) + PIXEL_CENTRE) * (w / iw) - PIXEL_CENTRE
        ys = y0 + (np.arange(ih) + PIXEL_CENTRE) * (h / ih) - PIXEL_CENTRE
        mx, my = _bilinear_grid(map_x, xs, ys), _bilinear_grid(map_y, xs, ys)
    xy, frac = cv2.convertMaps(np.ascontiguousarray(mx, np.float32), np.ascontiguousarray(my, np.float32), cv2.CV_16SC2)
    return CropMaps(xy, frac, (int(out_w), int(out_h)))


def decode_raw_png(path: Path) -> np.ndarray:
    """Read a stereo/left PNG: must be an 8-bit single-channel 1280x960 Bayer mosaic (formats.md A4)."""
    data = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise raw.RobotCarFormatError(f"{path}: expected a readable PNG, got an undecodable file of {data.size} bytes")
    cut = truncated_image(data)
    if cut:
        raise raw.RobotCarFormatError(f"{path}: expected a complete Bayer PNG, got {cut}")
    if img.ndim != 2 or img.dtype != np.uint8 or img.shape != (UNDISTORTED_HEIGHT, UNDISTORTED_WIDTH):
        raise raw.RobotCarFormatError(
            f"{path}: expected an 8-bit single-channel {UNDISTORTED_WIDTH}x{UNDISTORTED_HEIGHT} Bayer PNG, "
            f"got dtype {img.dtype} shape {img.shape}"
        )
    return img


def process_mosaic(mosaic: np.ndarray, maps: CropMaps) -> np.ndarray:
    """GBRG mosaic -> processed image (BGR order, as ``cv2.imencode`` expects): demosaic, remap, resize.

    ``COLOR_BayerGR2BGR`` is the BGR twin of :data:`raw.GBRG_TO_RGB` (same interpolation, channels reversed).
    """
    bgr = cv2.cvtColor(mosaic, cv2.COLOR_BayerGR2BGR)
    und = cv2.remap(bgr, maps.xy, maps.frac, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    h, w = maps.frac.shape
    if (w, h) == maps.size:
        return und
    return cv2.resize(und, maps.size, interpolation=cv2.INTER_AREA)


def encode_png(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", image, list(IMAGE_PNG_PARAMS))
    if not ok:  # pragma: no cover - cv2 failure
        raise OSError("PNG encoding failed")
    return buf.tobytes()


def process_frame(src: Path, dst: Path, maps: CropMaps) -> None:
    dst.write_bytes(encode_png(process_mosaic(decode_raw_png(src), maps)))


def _init_worker(state: dict) -> None:
    cv2.setNumThreads(1)
    os.environ["OMP_NUM_THREADS"] = "1"
    _STATE.update(state)


def _run_task(task: tuple) -> tuple:
    """-> ``(kind, key, error message or None, skipped [(path, message)], stats)``."""
    kind, key, args = task
    skip = _STATE["skip_corrupt"]
    try:
        if kind == "image":
            src, dst = args
            process_frame(Path(src), Path(dst), _STATE["maps"])
            return kind, key, None, [], {}
        if kind == "gt_build":
            scan_paths, transforms, k, dst = args
            depth, n_points, skipped = gtm.accumulate_depth([Path(p) for p in scan_paths], transforms, k, skip)
            return kind, key, None, skipped, _write_gt(depth, Path(dst), n_points)
        if kind == "gt_released":
            src, fmt, dst = args
            return kind, key, None, [], _write_gt(gtm.read_released_gt(Path(src), fmt), Path(dst), -1)
        if kind == "released_image":
            src, dst = args
            image = adds_release.process_released_image(Path(src), _STATE["size"], _STATE["crop"])
            Path(dst).write_bytes(encode_png(image))
            return kind, key, None, [], {}
    except (raw.RobotCarFormatError, DataError) as exc:
        return kind, key, str(exc), [], {"corrupt": True}
    raise ValueError(f"unknown task kind {kind!r}")  # pragma: no cover - internal


def _write_gt(depth: np.ndarray, dst: Path, n_points: int) -> dict:
    """Write the GT PNG; return its statistics (points accumulated, -1 if released; valid fractions)."""
    values = depth_png.quantise_depth(depth)
    dst.write_bytes(depth_png.encode_quantised_png(values))
    x0, y0, w, h = _STATE["crop"]
    stored = values > 0
    return {
        "points": int(n_points),
        "coverage": float(stored.mean()),
        "coverage_crop": float(stored[y0 : y0 + h, x0 : x0 + w].mean()),
    }


@contextmanager
def _single_thread_cv2() -> Iterator[None]:
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def _execute(tasks: list[tuple], state: dict, workers: int, progress: bool) -> Iterator[tuple]:
    """Run tasks in-process (workers <= 1) or on spawned workers; yields results in completion order.

    A worker that dies without an error raises :class:`pipeline.utils.workers.WorkerDied` (never a hang).
    """
    bar = tqdm(total=len(tasks), desc="extract robotcar", unit="task", disable=not progress)
    try:
        if workers <= 1 or len(tasks) <= 1:
            saved = dict(_STATE)
            _STATE.clear()
            _STATE.update(state)
            try:
                with _single_thread_cv2():
                    for task in tasks:
                        yield _run_task(task)
                        bar.update(1)
            finally:
                _STATE.clear()
                _STATE.update(saved)
        else:
            for result in map_unordered(_run_task, tasks, workers, what="RobotCar extraction",
                                        initializer=_init_worker, initargs=(state,), chunksize=POOL_CHUNKSIZE):
                yield result
                bar.update(1)
    finally:
        bar.close()


# ---------------------------------------------------------------------------------------------------------
# Inputs (main process)
# ---------------------------------------------------------------------------------------------------------


def _require(path: Path, what: str) -> Path:
    if not path.is_file():
        raise DataError(f"{path}: expected {what}, got no such file")
    return path


@dataclass(frozen=True, eq=False)
class Camera:
    model: raw.CameraModel
    map_x: np.ndarray
    map_y: np.ndarray
    files: tuple[Path, ...]


def load_camera(root: Path) -> Camera:
    """``models/stereo_wide_left.txt`` and its LUT (formats.md A5); missing or malformed -> DataError."""
    models = root / MODELS_DIR
    txt = _require(models / f"{CAMERA_MODEL_NAME}.txt", f"the {CAMERA_MODEL_NAME} camera model (formats.md A5)")
    model = raw.read_camera_model(models, CAMERA_MODEL_NAME)
    _require(model.lut_path, f"the {CAMERA_MODEL_NAME} distortion LUT (formats.md A5)")
    map_x, map_y = raw.read_distortion_lut(model.lut_path, UNDISTORTED_WIDTH, UNDISTORTED_HEIGHT)
    return Camera(model, map_x, map_y, (txt, model.lut_path))


def _read_extrinsics(root: Path, sensor: str) -> np.ndarray:
    path = _require(root / EXTRINSICS_DIR / f"{sensor}.txt", f"the {sensor} extrinsics 'x y z roll pitch yaw'")
    return raw.read_extrinsics(path)


@dataclass(frozen=True, eq=False)
class PoseSource:
    """Vehicle poses ``T_world_vehicle`` at ``times``, read from ``path``."""

    times: np.ndarray
    vehicle: np.ndarray
    path: Path


def load_pose_source(root: Path, run_dir: Path, source: str) -> PoseSource:
    """Vehicle poses from ``vo/vo.csv`` (chained, formats.md A8) or ``gps/ins.csv`` + ``extrinsics/ins.txt``."""
    if source == "vo":
        path = _require(run_dir / VO_FILE, "visual odometry vo/vo.csv (formats.md A8)")
        try:
            series = raw.chain_vo(raw.read_vo(path))
        except DataError:
            raise
        except ValueError as exc:
            raise DataError(f"{path}: {exc}") from None
        return PoseSource(series.timestamps, series.poses, path)
    if source == "ins":
        path = _require(run_dir / INS_FILE, "the INS solution gps/ins.csv (formats.md A8)")
        ins = raw.read_ins(path)
        vehicle = gtm.vehicle_poses_from_ins(ins.poses, _read_extrinsics(root, "ins"))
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
        return self.folder / IMAGE_DIR / f"{int(self.timestamps[i])}.png"

    @property
    def has_pose(self) -> np.ndarray:
        return np.isfinite(self.t_world_cam[:, 0, 0])


def load_run(root: Path, name: str, condition: str, cfg: RobotCarExtractConfig, camera: Camera) -> RunInputs:
    folder = root / name
    if not folder.is_dir():
        raise DataError(f"{folder}: expected the run folder of {name} (formats.md A1), got no such directory")
    ts_path = _require(folder / STEREO_TIMESTAMPS, "the stereo frame list stereo.timestamps (formats.md A2)")
    table = raw.read_timestamps(ts_path)
    image_dir = folder / IMAGE_DIR
    if not image_dir.is_dir():
        raise DataError(f"{image_dir}: expected the stereo/left PNG folder (formats.md A1), got no such directory")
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


# ---------------------------------------------------------------------------------------------------------
# Selection (main process)
# ---------------------------------------------------------------------------------------------------------


@dataclass
class RunPlan:
    run: RunInputs
    test: list[splits.SelectedFrame]
    train: splits.TrainSelection
    candidates: np.ndarray  # train candidates (before the static filter)
    step: np.ndarray
    png_absent: int
    no_pose: int
    gt_source: str  # "built" | "released"
    gt_tasks: dict[int, tuple] = field(default_factory=dict)
    scans_absent: int = 0
    external: dict[str, str] = field(default_factory=dict)  # sha256 of test list / mapping files
    gt_files: list[Path] = field(default_factory=list)
    lms_files: list[Path] = field(default_factory=list)
    released: list[adds_release.ReleasedFrame] = field(default_factory=list)  # ADDS's released test frames
    unmapped: dict = field(default_factory=dict)  # ADDS list names the mapping lacks (adds_unmapped: skip)

    @property
    def test_count(self) -> int:
        return len(self.test) + len(self.released)

    @property
    def gt_kind(self) -> str:
        return "gt_released" if self.gt_source == "released" else "gt_build"


def _test_frames(run: RunInputs, cfg: RobotCarExtractConfig) -> tuple[list[splits.SelectedFrame], dict[str, str]]:
    """Test rows of a run: from the community list if configured, else strided test chunks."""
    index_of = {int(t): i for i, t in enumerate(run.timestamps)}
    external: dict[str, str] = {}
    if run.name not in cfg.test_list:
        in_chunks = np.flatnonzero(np.isin(run.chunks, cfg.test_chunks))
        picked = splits.strided_test_indices(in_chunks, cfg.test_stride)
        frames = [splits.SelectedFrame(int(i), splits.SPLIT_TEST, splits.ROLE_TARGET) for i in picked]
        return [f for f in frames if run.png_present[f.index]], external
    list_path = Path(cfg.test_list[run.name])
    if cfg.test_list_format == "rnw":
        wanted = [(t, None) for t in splits.read_rnw_test_list(list_path)]
    else:
        if run.name not in cfg.adds_mapping:
            raise ConfigError(
                f"extract.robotcar.adds_mapping: expected a mapping file for run {run.name} "
                f"(test_list_format is 'adds')"
            )
        map_path = Path(cfg.adds_mapping[run.name])
        mapping = splits.read_adds_mapping(map_path)
        external[str(map_path)] = sha256_file(map_path)
        names = splits.read_adds_test_list(list_path)
        unmapped = [idx for idx in names if idx not in mapping]
        if unmapped and cfg.adds_unmapped == "error":
            raise DataError(unmapped_message(map_path, list_path, names, unmapped))
        wanted = [(mapping[idx], idx) for idx in names if idx in mapping]
        if unmapped:
            external["unmapped"] = unmapped_summary(names, unmapped)  # popped by plan_run
    external[str(list_path)] = sha256_file(list_path)
    frames = []
    for t, adds_index in wanted:
        if t not in index_of:
            raise DataError(
                f"{list_path}: expected test frame {t} in {run.folder / STEREO_TIMESTAMPS}, got no such frame"
            )
        i = index_of[t]
        if not run.png_present[i]:
            raise DataError(f"{run.png(i)}: expected the PNG of listed test frame {t}, got no such file")
        frames.append(splits.SelectedFrame(i, splits.SPLIT_TEST, splits.ROLE_TARGET, adds_index=adds_index))
    frames.sort(key=lambda f: f.index)
    return frames, external


#: ADDS names of the mapped traversals start with this; others carry a 4-digit prefix (datasets.md §1.3)
ADDS_MAPPED_PREFIX = "0000"


def unmapped_summary(names: list[str], unmapped: list[str]) -> dict:
    """``{listed, unmapped, prefixes: {prefix: count}, first: [...]}`` of an ADDS list's unmappable names."""
    prefixes: dict[str, int] = {}
    for idx in unmapped:
        prefixes[idx[:4]] = prefixes.get(idx[:4], 0) + 1
    return {"listed": len(names), "unmapped": len(unmapped), "prefixes": dict(sorted(prefixes.items())),
            "first": unmapped[:3]}


def unmapped_message(map_path: Path, list_path: Path, names: list[str], unmapped: list[str]) -> str:
    """One line: how many names of the list the mapping lacks, by prefix, and the two ways on."""
    info = unmapped_summary(names, unmapped)
    by_prefix = ", ".join(f"{p}... {n}" for p, n in info["prefixes"].items())
    return (f"{map_path}: expected every ADDS index of {list_path} ({info['listed']} names), got {info['unmapped']} "
            f"not in the mapping (by prefix: {by_prefix}; first: {', '.join(info['first'])}); names not starting "
            f"{ADDS_MAPPED_PREFIX} look like frames of other traversals (an assumption, docs/real_data.md): score "
            "ADDS's released test images instead (extract.robotcar.adds_release) or set "
            f"extract.robotcar.adds_unmapped=skip to score the {info['listed'] - info['unmapped']} mapped frames")


def plan_run(run: RunInputs, cfg: RobotCarExtractConfig, excluded: frozenset[int] = frozenset()) -> RunPlan:
    """Train and test rows of one run; ``excluded`` line indices (skipped corrupt PNGs) are left out."""
    # chunks are numbered 1..N per traversal and stereo.timestamps lists every frame of every chunk
    # (downloaded or not): a configured chunk beyond the last is a typo that would leave a split empty
    present = {int(c) for c in np.unique(run.chunks)}
    own_test = run.name not in cfg.test_list and run.name not in cfg.adds_release
    wanted = set(cfg.train_chunks) | (set(cfg.test_chunks) if own_test else set())
    beyond = sorted(c for c in wanted if c > max(present, default=0))
    if beyond:
        raise DataError(f"{run.folder / STEREO_TIMESTAMPS}: expected chunks {beyond} "
                        f"(extract.robotcar.train_chunks / test_chunks), got only chunks {sorted(present)}; "
                        "fix the chunk lists")
    released: list[adds_release.ReleasedFrame] = []
    if run.name in cfg.adds_release:
        names = None
        if run.name in cfg.test_list:
            if cfg.test_list_format != "adds":
                raise ConfigError(f"extract.robotcar.test_list: run {run.name} reads ADDS's released test set "
                                  "(adds_release), so its list must be an ADDS val_files.txt (test_list_format: adds)")
            names = splits.read_adds_test_list(cfg.test_list[run.name])
        released = adds_release.list_released(run.name, cfg.adds_release[run.name], names)
        test, external = [], {}
    else:
        test, external = _test_frames(run, cfg)
    unmapped = external.pop("unmapped", {})
    test = [f for f in test if f.index not in excluded]
    in_train_chunks = np.isin(run.chunks, cfg.train_chunks)
    test_idx = np.array([f.index for f in test], dtype=np.int64)
    is_test = np.zeros(len(run.timestamps), dtype=bool)
    is_test[test_idx] = True
    usable = in_train_chunks & run.png_present & ~is_test
    no_pose = int((usable & ~run.has_pose).sum())
    cand_mask = usable & run.has_pose
    cand_mask[list(excluded)] = False
    candidates = np.flatnonzero(cand_mask)
    step = splits.step_translations(run.t_world_cam[:, :3, 3])
    train = splits.select_train(candidates, step, cfg.static_threshold_m)
    in_chunks = np.isin(run.chunks, tuple(cfg.train_chunks) + tuple(cfg.test_chunks))
    png_absent = int((in_chunks & ~run.png_present).sum())
    gt_source = "released" if run.name in cfg.released_gt or released else "built"
    return RunPlan(run, test, train, candidates, step, png_absent, no_pose, gt_source, external=external,
                   released=released, unmapped=unmapped)


# ---------------------------------------------------------------------------------------------------------
# Ground-truth tasks (main process)
# ---------------------------------------------------------------------------------------------------------


def _plan_gt(plan: RunPlan, cfg: RobotCarExtractConfig, root: Path, camera: Camera, out_dir: Path) -> None:
    run = plan.run
    gt_dir = out_dir / "gt" / run.name
    for f in plan.released:
        plan.gt_files.append(f.gt)
        plan.gt_tasks[f.frame_id] = ("gt_released", (run.name, f.frame_id),
                                     (str(f.gt), "adds_png", str(gt_dir / f"{f.frame_id}.png")))
    if plan.released:
        return
    if plan.gt_source == "released":
        folder = Path(cfg.released_gt[run.name])
        if not folder.is_dir():
            raise DataError(f"{folder}: expected the released GT folder of {run.name}, got no such directory")
        for f in plan.test:
            t = int(run.timestamps[f.index])
            src = gtm.find_released_gt(folder, cfg.released_gt_format, t, f.adds_index)
            plan.gt_files.append(src)
            plan.gt_tasks[f.index] = (
                "gt_released",
                (run.name, f.index),
                (str(src), cfg.released_gt_format, str(gt_dir / f"{t}.png")),
            )
        return
    if not plan.test:
        return
    lms_ts = _require(run.folder / LMS_TIMESTAMPS, "the lms_front scan list lms_front.timestamps (formats.md A2)")
    scan_times = raw.read_timestamps(lms_ts)[:, 0]
    lms_dir = run.folder / LMS_DIR
    names = {e.name for e in os.scandir(lms_dir) if e.is_file()} if lms_dir.is_dir() else set()
    plan.lms_files = [lms_dir / n for n in sorted(names) if n.endswith(".bin")]
    present = np.array([f"{int(s)}.bin" in names for s in scan_times], dtype=bool)
    source = load_pose_source(root, run.folder, cfg.gt_pose_source)
    g_laser = _read_extrinsics(root, LMS_DIR)
    window_us = int(round(cfg.gt_window_s * gtm.MICROSECONDS))
    k = camera.model.K
    absent = set()
    for f in plan.test:
        t = int(run.timestamps[f.index])
        idx = gtm.window_indices(scan_times, t, window_us)
        absent.update(int(i) for i in idx[~present[idx]])
        idx = idx[present[idx]]
        if idx.size == 0:
            raise DataError(
                f"{lms_dir}: expected lms_front scans within +-{cfg.gt_window_s} s of test frame {t} "
                f"(formats.md A7), got none"
            )
        transforms = gtm.laser_to_image_transforms(
            source.times, source.vehicle, scan_times[idx], t, g_laser, camera.model.G_camera_image, source.path
        )
        paths = [str(lms_dir / f"{int(s)}.bin") for s in scan_times[idx]]
        plan.gt_tasks[f.index] = ("gt_build", (run.name, f.index), (paths, transforms, k, str(gt_dir / f"{t}.png")))
    plan.scans_absent = len(absent)


# ---------------------------------------------------------------------------------------------------------
# Manifest rows
# ---------------------------------------------------------------------------------------------------------


def _rows(plan: RunPlan, k: Intrinsics) -> list[dict]:
    run = plan.run
    rows = []
    frames = sorted(list(plan.train.frames) + plan.test, key=lambda f: f.index)
    for f in frames:
        i = f.index
        t = int(run.timestamps[i])
        pose = run.t_world_cam[i]
        has_pose = bool(np.isfinite(pose[0, 0]))
        trans, speeds = {}, []
        for name, j in (("prev", f.prev), ("next", f.next)):
            if j is None or not has_pose or not np.isfinite(run.t_world_cam[j, 0, 0]):
                trans[name] = None
                continue
            d = float(np.linalg.norm(run.t_world_cam[j, :3, 3] - pose[:3, 3]))
            trans[name] = d
            speeds.append(d / (abs(int(run.timestamps[j]) - t) / gtm.MICROSECONDS))
        rows.append(
            {
                "dataset": DATASET,
                "sequence": run.name,
                "condition": run.condition,
                "split": f.split,
                "frame_id": str(t),
                "timestamp_us": t,
                "chunk": int(run.chunks[i]),
                "role": f.role,
                "image": f"images/{run.name}/{t}.png",
                "prev_id": None if f.prev is None else str(int(run.timestamps[f.prev])),
                "next_id": None if f.next is None else str(int(run.timestamps[f.next])),
                "fx": k.fx,
                "fy": k.fy,
                "cx": k.cx,
                "cy": k.cy,
                "width": k.width,
                "height": k.height,
                "gt_depth": f"gt/{run.name}/{t}.png" if f.split == splits.SPLIT_TEST else None,
                "T_world_cam": [float(v) for v in pose.reshape(16)] if has_pose else None,
                "translation_prev_m": trans["prev"],
                "translation_next_m": trans["next"],
                "speed_mps": float(np.mean(speeds)) if speeds else None,
                "md4all_train": None,
            }
        )
    for f in plan.released:  # ADDS's released test frames: no timestamp, chunk, neighbours or pose
        rows.append(
            {
                "dataset": DATASET, "sequence": run.name, "condition": run.condition, "split": splits.SPLIT_TEST,
                "frame_id": f.frame_id,
                "timestamp_us": int(f.index),  # the ADDS index (ADDS releases no timestamps; manifest docstring)
                "chunk": None, "role": splits.ROLE_TARGET, "image": f"images/{run.name}/{f.frame_id}.png",
                "prev_id": None, "next_id": None, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                "width": k.width, "height": k.height, "gt_depth": f"gt/{run.name}/{f.frame_id}.png",
                "T_world_cam": None, "translation_prev_m": None, "translation_next_m": None, "speed_mps": None,
                "md4all_train": None,
            }
        )
    return rows


def _frame_table(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=list(manifest.FRAME_COLUMNS))
    for col in ("translation_prev_m", "translation_next_m", "speed_mps"):
        df[col] = df[col].astype("float64")
    return df.sort_values(["sequence", "timestamp_us"], kind="stable").reset_index(drop=True)


# ---------------------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------------------


def select_setting(cfg: RobotCarExtractConfig, setting: str) -> CropSetting:
    if setting not in cfg.settings:
        raise ConfigError(f"extract.robotcar.setting: unknown setting {setting!r}; defined: {sorted(cfg.settings)}")
    return cfg.settings[setting]


def run_extract(
    cfg: RobotCarExtractConfig,
    root: Path,
    setting: str,
    out: Path,
    workers: int,
    skip_corrupt: bool = False,
    progress: bool = True,
    params_used: dict | None = None,
) -> dict:
    """Extract the runs of ``cfg.runs`` under the RobotCar ``root`` into ``out`` (module docstring).

    Returns the summary dict (also written to ``out/summary.json``; :func:`format_summary` renders it).
    Raises :class:`DataError` on bad input and :class:`~pipeline.config.ConfigError` on a bad setting.
    """
    start = time.perf_counter()
    root, out = Path(root), Path(out)
    crop = select_setting(cfg, setting)
    camera = load_camera(root)
    k_model = model_intrinsics(camera.model.fx, camera.model.fy, camera.model.cx, camera.model.cy)
    k_out = processed_intrinsics(k_model, crop)
    if cfg.adds_release and setting != adds_release.RELEASE_SETTING:
        raise ConfigError(f"extract.robotcar.adds_release: ADDS's released test images are in the "
                          f"{adds_release.RELEASE_SETTING} crop; got setting {setting!r} (use -S extract.robotcar."
                          f"setting={adds_release.RELEASE_SETTING}, or drop adds_release)")
    runs = [load_run(root, name, cfg.runs[name], cfg, camera) for name in sorted(cfg.runs)]
    plans = [plan_run(run, cfg) for run in runs]
    maps = crop_maps(camera.map_x, camera.map_y, crop, exact=EXACT_RESAMPLING)
    state = {"maps": maps, "skip_corrupt": skip_corrupt, "crop": crop.crop, "size": crop.size}
    with atomic_directory(out) as tmp:
        for plan in plans:
            _plan_gt(plan, cfg, root, camera, tmp)
            (tmp / "images" / plan.run.name).mkdir(parents=True)
            (tmp / "gt" / plan.run.name).mkdir(parents=True)
        results = _run_all(plans, tmp, state, workers, progress)
        skipped = _apply_skips(plans, results, cfg, tmp, skip_corrupt)
        rows = [r for plan in plans for r in _rows(plan, k_out)]
        df = _frame_table(rows)
        counts = published_count_report(df, setting)
        metadata = _metadata(root, plans, camera, cfg, setting, crop, k_out, params_used)
        metadata["published_counts"] = counts
        manifest.write_frames(tmp / FRAMES_FILE, df, metadata)
        summary = _summary(plans, df, results, skipped, root, setting, crop, k_out, cfg)
        summary["published_counts"] = counts
        seconds = time.perf_counter() - start
        summary |= {
            "seconds": round(seconds, 3),
            "frames_per_second": round(len(df) / seconds, 2) if seconds > 0 else None,
            "workers": int(workers),
        }
        # the file is part of the cached output: only what a rerun reproduces (timings go to the stage metrics)
        reproducible = {k: v for k, v in summary.items() if k not in TIMING_KEYS}
        atomic_write_text(tmp / SUMMARY_FILE, json.dumps(reproducible, indent=2, sort_keys=True) + "\n")
    return summary


#: the published split sizes a setting's counts are compared with (the RNW/STEPS lists for M*, ADDS's otherwise)
COUNT_PROTOCOL = {"Mstar": "robotcar_rnw"}


def published_count_report(df: pd.DataFrame, setting: str) -> dict:
    """Target counts per split x condition beside the published ones of the setting's protocol (issue 14)."""
    targets = df[df["role"] == splits.ROLE_TARGET]
    extracted = {key: int(n) for key, n in targets.groupby(["split", "condition"]).size().items()}
    protocol = COUNT_PROTOCOL.get(setting, "robotcar_adds")
    return published.count_report(protocol, published.compare_counts(protocol, extracted))


def _run_all(plans: list[RunPlan], tmp: Path, state: dict, workers: int, progress: bool) -> dict:
    tasks = [task for plan in plans for task in plan.gt_tasks.values()]  # long tasks first
    for plan in plans:
        run = plan.run
        for f in sorted(list(plan.train.frames) + plan.test, key=lambda f: f.index):
            dst = tmp / "images" / run.name / f"{int(run.timestamps[f.index])}.png"
            tasks.append(("image", (run.name, f.index), (str(run.png(f.index)), str(dst))))
        for f in plan.released:
            dst = tmp / "images" / run.name / f"{f.frame_id}.png"
            tasks.append(("released_image", (run.name, f.frame_id), (str(f.image), str(dst))))
    results = {}
    stream = _execute(tasks, state, workers, progress)
    try:
        for kind, key, error, skipped, stats in stream:
            if error is not None and not (state["skip_corrupt"] and stats.get("corrupt")):
                raise DataError(error)
            results[(kind, key)] = (error, skipped, stats)
    finally:
        stream.close()  # on an error: terminate the pool now, before the partial output is removed
    return results


def _apply_skips(plans: list[RunPlan], results: dict, cfg: RobotCarExtractConfig, tmp: Path, skip: bool) -> list:
    """Record skipped files; drop frames whose PNG was corrupt and rebuild those runs' selections."""
    skipped: dict[str, str] = {}
    corrupt: dict[str, set[int]] = {}
    for (kind, (run_name, index)), (error, scan_skips, _) in results.items():
        for path, msg in scan_skips:
            skipped[path] = msg
        if error is not None:
            plan = next(p for p in plans if p.run.name == run_name)
            if isinstance(index, str):  # a released ADDS frame (image or GT): drop it and both its files
                skipped[error.split(": ", 1)[0]] = error
                plan.released = [f for f in plan.released if f.frame_id != index]
                plan.gt_tasks.pop(index, None)
                for sub in ("images", "gt"):
                    (tmp / sub / run_name / f"{index}.png").unlink(missing_ok=True)
                continue
            skipped[str(plan.run.png(index)) if kind == "image" else error.split(": ", 1)[0]] = error
            if kind == "image":
                corrupt.setdefault(run_name, set()).add(index)
    for i, plan in enumerate(plans):
        bad = corrupt.get(plan.run.name)
        if not bad:
            continue
        before = {f.index for f in list(plan.train.frames) + plan.test}
        new = plan_run(plan.run, cfg, frozenset(bad))
        new.gt_tasks = {k: v for k, v in plan.gt_tasks.items() if k not in bad}
        new.scans_absent, new.gt_files, new.lms_files = plan.scans_absent, plan.gt_files, plan.lms_files
        new.released = plan.released
        after = {f.index for f in list(new.train.frames) + new.test}
        for index in sorted(before - after):
            t = int(plan.run.timestamps[index])
            for sub in ("images", "gt"):
                (tmp / sub / plan.run.name / f"{t}.png").unlink(missing_ok=True)
        plans[i] = new
    return [{"file": p, "reason": skipped[p]} for p in sorted(skipped)]


def _metadata(root, plans, camera, cfg, setting, crop, k_out, params_used) -> dict:
    files, content = [], list(camera.files)
    for plan in plans:
        files += list(plan.run.png_files) + plan.lms_files
        content += list(plan.run.content_files)
    ext_dir = root / EXTRINSICS_DIR
    if ext_dir.is_dir():
        content += sorted(p for p in ext_dir.iterdir() if p.is_file() and p.suffix == ".txt")
    external = {}
    for plan in plans:
        external.update(plan.external)
        if plan.released:
            folder = Path(cfg.adds_release[plan.run.name])
            files_read = [f.image for f in plan.released] + [f.gt for f in plan.released]
            external[str(folder)] = manifest.fingerprint(folder.parent, files_read)
        elif plan.gt_source == "released" and plan.gt_files:
            folder = Path(cfg.released_gt[plan.run.name])
            external[str(folder)] = manifest.fingerprint(folder, plan.gt_files)
    m = camera.model
    return {
        "dataset": DATASET,
        "raw_fingerprint": manifest.fingerprint(root, files, content),
        "external_fingerprints": external,
        "setting": {"name": setting, "crop": list(crop.crop), "size": list(crop.size)},
        "intrinsics": {
            "fx": k_out.fx,
            "fy": k_out.fy,
            "cx": k_out.cx,
            "cy": k_out.cy,
            "width": k_out.width,
            "height": k_out.height,
            "convention": "pixel centres at integers; cx' = (cx - x0 + 0.5) * sx - 0.5",
        },
        "camera_model": {
            "name": CAMERA_MODEL_NAME,
            "fx": m.fx,
            "fy": m.fy,
            "cx": m.cx,
            "cy": m.cy,
            "G_camera_image": m.G_camera_image.tolist(),
            "undistorted_size": [UNDISTORTED_WIDTH, UNDISTORTED_HEIGHT],
        },
        "poses": {
            "motion_source": cfg.motion_source,
            "T_world_cam": "camera = stereo/left image frame (x right, y down, z forward); world = first VO "
            "frame (vo) or NED at the first INS position (ins)",
        },
        "gt": {
            "format": "16-bit PNG, depth_m * 256, 0 = invalid, undistorted 1280x960",
            "sources": {plan.run.name: plan.gt_source for plan in plans},
            "window_s": cfg.gt_window_s,
            "pose_source": cfg.gt_pose_source,
            "min_depth_m": gtm.GT_MIN_DEPTH_M,
        },
        "params_used": params_used if params_used is not None else to_dict(cfg),
    }


def _summary(plans, df, results, skipped, root, setting, crop, k_out, cfg) -> dict:
    counts: dict = {}
    for split in splits.SPLIT_TRAIN, splits.SPLIT_TEST:
        for cond in sorted(set(cfg.runs.values())):
            sel = df[(df["split"] == split) & (df["condition"] == cond)]
            counts.setdefault(split, {})[cond] = {
                "targets": int((sel["role"] == splits.ROLE_TARGET).sum()),
                "neighbours": int((sel["role"] == splits.ROLE_NEIGHBOUR).sum()),
            }
    runs = {}
    for plan in plans:
        run = plan.run
        keys = [(plan.gt_kind, (run.name, f.index)) for f in plan.test]
        keys += [("gt_released", (run.name, f.frame_id)) for f in plan.released]
        stats = [results[key][2] for key in keys if key in results]
        targets = [f for f in plan.train.frames if f.role == splits.ROLE_TARGET]
        runs[run.name] = {
            "condition": run.condition,
            "frames_listed": int(len(run.timestamps)),
            "png_absent": plan.png_absent,
            "train_candidates": int(len(plan.candidates)),
            "static_dropped": plan.train.static,
            "isolated_dropped": plan.train.isolated,
            "no_pose": plan.no_pose,
            "train_sequences": plan.train.sequences,
            "train_targets": len(targets),
            "train_neighbours": len(plan.train.frames) - len(targets),
            "test": plan.test_count,
            "test_source": ("adds_release" if plan.released else "test_list" if run.name in cfg.test_list
                            else "test_chunks"),
            **({"adds_unmapped": plan.unmapped} if plan.unmapped else {}),
            "gt_source": plan.gt_source,
            "gt_scans_absent": plan.scans_absent,
            "gt_mean_coverage": round(float(np.mean([s["coverage"] for s in stats])), 5) if stats else None,
            "gt_mean_coverage_crop": round(float(np.mean([s["coverage_crop"] for s in stats])), 5) if stats else None,
        }
    return {
        "dataset": DATASET,
        "setting": setting,
        "crop": list(crop.crop),
        "size": list(crop.size),
        "intrinsics": {"fx": k_out.fx, "fy": k_out.fy, "cx": k_out.cx, "cy": k_out.cy},
        "counts": counts,
        "frames": int(len(df)),
        "runs": runs,
        "skipped": [{"file": _rel(s["file"], root), "reason": s["reason"]} for s in skipped],
    }


def _rel(path: str, root: Path) -> str:
    try:
        return Path(path).relative_to(root).as_posix()
    except ValueError:
        return path


def format_summary(summary: dict) -> str:
    """A few human-readable lines of a :func:`run_extract` summary (for the CLI)."""
    lines = [f"robotcar extract ({summary['setting']}: crop {summary['crop']} -> {summary['size']})"]
    for split, by_cond in summary["counts"].items():
        parts = [f"{c} {v['targets']} targets + {v['neighbours']} neighbours" for c, v in by_cond.items()]
        lines.append(f"  {split}: " + "; ".join(parts))
    for name, r in summary["runs"].items():
        cov = r["gt_mean_coverage_crop"]
        lines.append(
            f"  {name} ({r['condition']}): static dropped {r['static_dropped']}, isolated {r['isolated_dropped']}, "
            f"PNG absent {r['png_absent']}, GT {r['gt_source']}"
            + (f" (coverage in crop {100 * cov:.1f} %)" if cov is not None else "")
        )
    if summary["skipped"]:
        lines.append(f"  skipped {len(summary['skipped'])} corrupt file(s), e.g. {summary['skipped'][0]['file']}")
    if "seconds" in summary:
        lines.append(
            f"  {summary['seconds']:.1f} s, {summary['frames_per_second']} frames/s with {summary['workers']} worker(s)"
        )
    return "\n".join(lines)
