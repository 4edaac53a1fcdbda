"""The extraction's file-writing tasks and the worker side that runs them.

A task is ``(kind, key, args)``, a picklable tuple; ``key`` names what it writes (``(run, line index)``, or
``(run, ADDS index)`` for a released ADDS frame). Kinds and their ``args``:

* ``"image"``: ``(raw PNG, destination)``: the processed image (:func:`.image_processing.process_frame`);
* ``"released_image"``: ``(released image, destination)``: an ADDS released test image brought to the output
  size (:func:`.adds_release.process_released_image`);
* ``"gt_build"``: ``(scan paths, laser -> image transforms, K, destination)``: GT depth accumulated from
  ``lms_front`` scans (:func:`.groundtruth.accumulate_depth`; built by :mod:`.gt_tasks`);
* ``"gt_released"``: ``(released GT file, its format, destination)``: released GT, re-encoded.

:func:`execute` runs them in-process or on spawned workers; every worker holds the same read-only state
(:func:`worker_state`). Each result is ``(kind, key, error message or None, skipped [(path, message)],
stats)``; GT tasks' ``stats`` are the GT's statistics (:func:`_write_gt`), a corrupt input's ``{"corrupt": True}``.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np
from tqdm import tqdm

from pipeline.config import CropSetting
from pipeline.data import depth_png
from pipeline.data.errors import DataError
from pipeline.data.robotcar import adds_release, raw
from pipeline.data.robotcar import groundtruth as gtm
from pipeline.data.robotcar.image_processing import CropMaps, encode_png, process_frame
from pipeline.utils.workers import map_unordered

#: Tasks handed to a worker at a time (small: GT tasks are ~50x longer than image tasks).
POOL_CHUNKSIZE = 4

_STATE: dict[str, Any] = {}  # worker state: crop maps, output size, skip_corrupt


def worker_state(maps: CropMaps, setting: CropSetting, skip_corrupt: bool) -> dict:
    """The state every task reads: the crop maps, the setting's crop and size, and ``skip_corrupt``."""
    return {"maps": maps, "skip_corrupt": skip_corrupt, "crop": setting.crop, "size": setting.size}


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


def execute(tasks: list[tuple], state: dict, workers: int, progress: bool) -> Iterator[tuple]:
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
