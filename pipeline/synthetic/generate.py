"""Generate the whole synthetic dataset (RobotCar + nuScenes raw trees) for one profile.

Work is split into independent tasks (one RobotCar frame, one run's laser scans, one nuScenes
scene...) that are pure functions of (params, seed, task), run on a process pool in any order:
outputs are identical whatever the worker count.  Everything is written into a temporary directory
that replaces ``out`` only when all tasks succeeded.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
from tqdm import tqdm

from pipeline.config import SynthConfig, to_dict
from pipeline.synthetic import nuscenes_writer, robotcar_writer
from pipeline.utils.atomic import atomic_directory
from pipeline.utils.workers import map_unordered

SUMMARY_FILE = "synthetic_summary.json"


@dataclass(frozen=True)
class Plans:
    robotcar: robotcar_writer.RobotCarPlan
    nuscenes: nuscenes_writer.NuScenesPlan


_STATE: dict = {}  # the plans, distortion maps and output directory of the running generation


def make_plans(cfg: SynthConfig, profile_name: str, seed: int) -> Plans:
    profile = cfg.selected(profile_name)
    return Plans(robotcar_writer.plan_robotcar(cfg, profile, seed), nuscenes_writer.plan_nuscenes(cfg, profile, seed))


def _tasks(plans: Plans) -> list[tuple]:
    """(kind, arguments, frames) with the longest tasks first for load balance."""
    tasks = [("nuscenes_scene", (i,), len(e.spec.camera_timestamps_us)) for i, e in enumerate(plans.nuscenes.scenes)]
    for r, run in enumerate(plans.robotcar.runs):
        tasks.append(("robotcar_lidar", (r,), 0))
        tasks.append(("robotcar_meta", (r,), 0))
        tasks += [("robotcar_frame", (r, f), 1) for f in range(len(run.frame_us))]
    return tasks


def _run_task(task: tuple) -> tuple[str, int, float]:
    kind, args, frames = task
    out: Path = _STATE["out"]
    plans: Plans = _STATE["plans"]
    t0 = time.perf_counter()
    if kind == "nuscenes_scene":
        nuscenes_writer.write_scene(out / "nuscenes", plans.nuscenes, *args)
    elif kind == "robotcar_frame":
        robotcar_writer.write_frame(out / "robotcar", plans.robotcar, *args, _STATE["maps"])
    elif kind == "robotcar_lidar":
        robotcar_writer.write_lidar(out / "robotcar", plans.robotcar, *args)
    elif kind == "robotcar_meta":
        robotcar_writer.write_run_metadata(out / "robotcar", plans.robotcar, *args)
    else:  # pragma: no cover - internal
        raise ValueError(kind)
    return kind, frames, time.perf_counter() - t0


def _init_worker(state: dict) -> None:
    cv2.setNumThreads(1)
    os.environ["OMP_NUM_THREADS"] = "1"
    _STATE.update(state)


def generate(
    cfg: SynthConfig,
    out: Path,
    profile_name: str | None = None,
    seed: int | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> dict:
    """Write ``out/robotcar`` and ``out/nuscenes`` (replacing ``out``); returns the summary dict."""
    profile_name = profile_name or cfg.profile
    seed = cfg.seed if seed is None else seed
    workers = cfg.workers if workers is None else workers
    start = time.perf_counter()
    plans = make_plans(cfg, profile_name, seed)
    profile = cfg.selected(profile_name)
    tasks = _tasks(plans)
    timings: dict[str, list[float]] = {}
    with atomic_directory(out) as tmp:
        robotcar_writer.write_static_files(tmp / "robotcar", profile)
        _STATE.update(out=tmp, plans=plans, maps=robotcar_writer.distortion_maps(profile))
        total = sum(max(t[2], 1) for t in tasks)
        bar = tqdm(total=total, desc="synth", unit="frame", disable=not progress)
        try:
            if workers > 1:
                # Each (spawned) worker gets the plans once; a worker that dies raises WorkerDied.
                for kind, frames, secs in map_unordered(_run_task, tasks, workers, what="the synthetic render",
                                                        initializer=_init_worker, initargs=(dict(_STATE),)):
                    timings.setdefault(kind, []).append(secs)
                    bar.update(max(frames, 1))
            else:
                for task in tasks:
                    kind, frames, secs = _run_task(task)
                    timings.setdefault(kind, []).append(secs)
                    bar.update(max(frames, 1))
        finally:
            bar.close()
            _STATE.clear()
        tables = nuscenes_writer.finalize(tmp / "nuscenes", plans.nuscenes)
        summary = _summary(plans, profile_name, seed, tables, cfg)
        # The tree holds only deterministic content; timings are returned (and written elsewhere).
        (tmp / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary | {"timing": _timing(plans, workers, timings, time.perf_counter() - start)}


def _summary(plans: Plans, profile_name, seed, tables, cfg) -> dict:
    rc_runs = {
        run.name: {
            "condition": run.condition,
            "frames": int(len(run.frame_us)),
            "frames_per_chunk": {int(c): int((run.frame_chunk == c).sum()) for c in sorted(set(run.frame_chunk))},
            "lidar_scans": int(len(run.lidar_us)),
            "test_stretches": int(run.frame_stretch.max() + 1),
        }
        for run in plans.robotcar.runs
    }
    ns_scenes = {}
    for e in plans.nuscenes.scenes:
        key = f"{e.spec.split}/{e.spec.condition}"
        d = ns_scenes.setdefault(key, {"scenes": 0, "keyframes": 0, "camera_frames": 0, "rendered_as": {},
                                       "locations": {}})
        d["scenes"] += 1
        d["rendered_as"][e.render_condition] = d["rendered_as"].get(e.render_condition, 0) + 1
        d["locations"][e.spec.location] = d["locations"].get(e.spec.location, 0) + 1
        d["keyframes"] += len(e.spec.lidar_timestamps_us)
        d["camera_frames"] += len(e.spec.camera_timestamps_us)
    return {
        "profile": profile_name,
        "seed": seed,
        "render_scale": plans.robotcar.profile.render_scale,
        "note": "images and depth rendered at render_scale of native size, then upsampled (see render.py)",
        "robotcar": rc_runs,
        "nuscenes": {"scenes": ns_scenes, "tables": tables},
        # The params that shape the data (not `workers`, which cannot change a byte of it).
        "params": {k: v for k, v in to_dict(cfg).items() if k != "workers"},
    }


def _timing(plans: Plans, workers: int, timings: dict, seconds: float) -> dict:
    per_frame = {}
    if "robotcar_frame" in timings:
        per_frame["robotcar_1280x960"] = sum(timings["robotcar_frame"]) / len(timings["robotcar_frame"])
    if "nuscenes_scene" in timings:
        n = sum(len(e.spec.camera_timestamps_us) for e in plans.nuscenes.scenes)
        per_frame["nuscenes_scene_per_camera_frame"] = sum(timings["nuscenes_scene"]) / max(n, 1)
    if "robotcar_lidar" in timings:
        per_frame["robotcar_lms_front_run"] = sum(timings["robotcar_lidar"]) / len(timings["robotcar_lidar"])
    return {
        "workers": workers,
        "seconds_total": round(seconds, 2),
        "seconds_per_task_one_worker": {k: round(v, 4) for k, v in per_frame.items()},
    }
