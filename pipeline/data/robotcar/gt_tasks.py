"""The ground-truth tasks of a run's test frames (run by :mod:`pipeline.data.robotcar.tasks`).

Per test frame, one of: ADDS's released GT of a released test frame; the run's released GT (``released_gt``,
found by timestamp or ADDS index); or GT built from the ``lms_front`` scans within ``+-gt_window_s`` of the
frame, with laser -> image transforms from ``gt_pose_source`` poses (:mod:`pipeline.data.robotcar.groundtruth`).
Runs in the main process: it fills the run plan's ``gt_tasks``, ``gt_files``, ``lms_files`` and ``scans_absent``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pipeline.config import RobotCarExtractConfig
from pipeline.data.errors import DataError
from pipeline.data.robotcar import groundtruth as gtm
from pipeline.data.robotcar import raw
from pipeline.data.robotcar.inputs import (
    LMS_DIR,
    LMS_TIMESTAMPS,
    Camera,
    load_pose_source,
    read_extrinsics,
    require_file,
)
from pipeline.data.robotcar.selection import RunPlan


def plan_gt(plan: RunPlan, cfg: RobotCarExtractConfig, root: Path, camera: Camera, out_dir: Path) -> None:
    """Add the GT task of every test frame of ``plan`` (writing under ``out_dir/gt/<run>``) to ``plan.gt_tasks``."""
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
    lms_ts = require_file(run.folder / LMS_TIMESTAMPS,
                          "the lms_front scan list lms_front.timestamps (docs/reference/raw_formats.md §A2)")
    scan_times = raw.read_timestamps(lms_ts)[:, 0]
    lms_dir = run.folder / LMS_DIR
    names = {e.name for e in os.scandir(lms_dir) if e.is_file()} if lms_dir.is_dir() else set()
    plan.lms_files = [lms_dir / n for n in sorted(names) if n.endswith(".bin")]
    present = np.array([f"{int(s)}.bin" in names for s in scan_times], dtype=bool)
    source = load_pose_source(root, run.folder, cfg.gt_pose_source)
    g_laser = read_extrinsics(root, LMS_DIR)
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
                f"(docs/reference/raw_formats.md §A7), got none"
            )
        transforms = gtm.laser_to_image_transforms(
            source.times, source.vehicle, scan_times[idx], t, g_laser, camera.model.G_camera_image, source.path
        )
        paths = [str(lms_dir / f"{int(s)}.bin") for s in scan_times[idx]]
        plan.gt_tasks[f.index] = ("gt_build", (run.name, f.index), (paths, transforms, k, str(gt_dir / f"{t}.png")))
    plan.scans_absent = len(absent)
