"""Contact sheets of paired renders: the same synthetic frames under every render condition.

    .venv/bin/python bench/synthetic_pictures.py --profile bench --out reports/figures/synthetic_bench.png

Rows: RobotCar test frames of the day run (rendered day-clear and night) and nuScenes val keyframes
(rendered day-clear, night, day-rain, night-rain), each with its GT depth. Frames are rendered from the
plans (``make_plans``), so no rendered tree is needed; renders are deterministic, so a sheet is the same
on every machine for the same code and params. Writes the PNG and a JSON of per-frame render seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import load_params  # noqa: E402
from pipeline.synthetic import nuscenes_writer, robotcar_writer  # noqa: E402
from pipeline.synthetic.generate import make_plans  # noqa: E402
from pipeline.synthetic.preview import colour_depth  # noqa: E402

CELL = (400, 225)  # width, height of one picture
ROBOTCAR_CONDITIONS = ("day-clear", "night")
NUSCENES_CONDITIONS = ("day-clear", "night", "day-rain", "night-rain")


def _cell(rgb: np.ndarray, label: str) -> np.ndarray:
    img = cv2.resize(np.ascontiguousarray(rgb), CELL, interpolation=cv2.INTER_AREA)
    cv2.putText(img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _bgr8(rgb: np.ndarray) -> np.ndarray:
    return np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)[..., ::-1]


def _supported(conditions: tuple[str, ...]) -> tuple[str, ...]:
    from pipeline.synthetic.render import CONDITIONS

    return tuple(c for c in conditions if c in CONDITIONS)


def robotcar_rows(plans, frames: int, timings: list) -> list[np.ndarray]:
    plan = plans.robotcar
    run = plan.runs[0]
    maps = robotcar_writer.distortion_maps(plan.profile)
    test = np.flatnonzero(run.frame_chunk == run.frame_chunk.max())
    rows = []
    for i in np.unique(np.linspace(0, len(test) - 1, frames).astype(int)):
        t_us = int(run.frame_us[test[i]])
        cells = []
        for condition in _supported(ROBOTCAR_CONDITIONS):
            t0 = time.perf_counter()
            rgb, depth, _ = robotcar_writer.render_frame(plan, run, t_us, maps, condition=condition)
            timings.append({"dataset": "robotcar", "condition": condition, "seconds": time.perf_counter() - t0})
            cells.append(_cell(_bgr8(rgb), f"RobotCar {condition}"))
        cells.append(_cell(colour_depth(depth, 60.0), "GT depth"))
        rows.append(cells)
    return rows


def nuscenes_rows(plans, frames: int, timings: list) -> list[np.ndarray]:
    plan = plans.nuscenes
    val = [e for e in plan.scenes if e.spec.split == "val"]
    rows = []
    for entry in val[: max(1, frames)][:frames]:
        t_us = int(entry.spec.camera_timestamps_us[len(entry.spec.camera_timestamps_us) // 2])
        cells = []
        for condition in _supported(NUSCENES_CONDITIONS):
            t0 = time.perf_counter()
            rgb, depth, _ = nuscenes_writer.render_camera(plan, entry, t_us, condition=condition)
            timings.append({"dataset": "nuscenes", "condition": condition, "seconds": time.perf_counter() - t0})
            cells.append(_cell(_bgr8(rgb), f"nuScenes {entry.spec.name} {condition}"))
        cells.append(_cell(colour_depth(depth, 80.0), "GT depth"))
        rows.append(cells)
    return rows


def sheet(rows: list[list[np.ndarray]]) -> np.ndarray:
    width = max(len(r) for r in rows)
    blank = np.zeros((CELL[1], CELL[0], 3), np.uint8)
    return np.concatenate([np.concatenate(r + [blank] * (width - len(r)), 1) for r in rows], 0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="default", help="synth profile whose plans are rendered")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    ap.add_argument("--robotcar-frames", type=int, default=3)
    ap.add_argument("--nuscenes-frames", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True, help="PNG to write (a .json of timings beside it)")
    args = ap.parse_args()
    cfg = load_params(args.params).synth
    plans = make_plans(cfg, args.profile, cfg.seed)
    timings: list[dict] = []
    rows = robotcar_rows(plans, args.robotcar_frames, timings) + nuscenes_rows(plans, args.nuscenes_frames, timings)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), sheet(rows))
    per = {}
    for t in timings:
        per.setdefault(f"{t['dataset']}/{t['condition']}", []).append(t["seconds"])
    summary = {"profile": args.profile, "seconds_per_frame": {k: round(float(np.mean(v)), 3) for k, v in per.items()}}
    args.out.with_suffix(".json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    print(args.out, json.dumps(summary["seconds_per_frame"]))


if __name__ == "__main__":
    main()
