"""``promptmono extract robotcar``: raw RobotCar runs -> processed images, test GT and ``frames.parquet``.

Entry point: :func:`run_extract`. Everything is built inside ``atomic_directory(out)``, so a failure leaves
no half-written output, and the result does not depend on the worker count (each file is a pure function
of its inputs; rows are sorted). Layout of ``out``:

* ``frames.parquet``: the manifest (:mod:`pipeline.data.manifest`), one row per train target, train
  neighbour and test frame (:mod:`.rows`; selection rules in :mod:`pipeline.data.robotcar.splits`, applied
  by :mod:`.selection`);
* ``images/<run>/<t>.png``: 8-bit RGB, the raw GBRG mosaic demosaiced, undistorted, cropped to the setting's
  ``(x0, y0, w, h)`` of the undistorted 1280x960 image and resized to its size (:mod:`.image_processing`);
  intrinsics in :mod:`pipeline.data.robotcar.intrinsics`;
* ``gt/<run>/<t>.png``: test GT depth, 16-bit ``depth * 256`` at 1280x960 (:mod:`.gt_tasks`, :mod:`.groundtruth`);
* ``summary.json``: counts, drops, skipped files; the returned summary (the stage metrics) adds ``seconds`` /
  ``frames_per_second`` / ``workers`` (:data:`TIMING_KEYS`, the only part that differs between identical runs,
  kept out of the file so a rerun reproduces the output's hash).

The steps: read the camera model and each run's frames and poses (:mod:`.inputs`; the pose and world-frame
conventions are there), select each run's frames (:mod:`.selection`), plan its GT (:mod:`.gt_tasks`), write
every image and GT file (:mod:`.tasks`, in worker processes), then the manifest and the summary. Frames
outside the pose source's time span have no pose: they are not used for training and test rows get a null
pose.

Bad input raises :class:`~pipeline.data.errors.DataError` (one line naming the file and what was
expected). With ``skip_corrupt`` an undecodable PNG (the frame is dropped, and train sequences are
rebuilt without it) or a truncated laser scan (left out of the GT accumulation) is recorded in
``summary.json["skipped"]`` instead. Frames listed in ``stereo.timestamps`` whose PNG is absent (a chunk
that was not downloaded, docs/reference/raw_formats.md §A2) are skipped and counted.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config import ConfigError, CropSetting, RobotCarExtractConfig, to_dict
from pipeline.data import manifest, published
from pipeline.data.errors import DataError
from pipeline.data.robotcar import adds_release, splits
from pipeline.data.robotcar import groundtruth as gtm
from pipeline.data.robotcar.gt_tasks import plan_gt
from pipeline.data.robotcar.image_processing import EXACT_RESAMPLING, crop_maps
from pipeline.data.robotcar.inputs import CAMERA_MODEL_NAME, EXTRINSICS_DIR, load_camera, load_run
from pipeline.data.robotcar.intrinsics import (
    UNDISTORTED_HEIGHT,
    UNDISTORTED_WIDTH,
    model_intrinsics,
    processed_intrinsics,
)
from pipeline.data.robotcar.rows import DATASET, frame_table, run_rows
from pipeline.data.robotcar.selection import RunPlan, plan_run
from pipeline.data.robotcar.tasks import execute, worker_state
from pipeline.utils.atomic import atomic_directory, atomic_write_text

FRAMES_FILE = "frames.parquet"
SUMMARY_FILE = "summary.json"
#: Summary keys that depend on the machine, not on the inputs.
TIMING_KEYS = ("seconds", "frames_per_second", "workers")


def select_setting(cfg: RobotCarExtractConfig, setting: str) -> CropSetting:
    """The crop setting named ``setting`` of ``cfg.settings``; an unknown name is a ConfigError."""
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
    state = worker_state(maps, crop, skip_corrupt)
    with atomic_directory(out) as tmp:
        for plan in plans:
            plan_gt(plan, cfg, root, camera, tmp)
            (tmp / "images" / plan.run.name).mkdir(parents=True)
            (tmp / "gt" / plan.run.name).mkdir(parents=True)
        results = _run_all(plans, tmp, state, workers, progress)
        skipped = _apply_skips(plans, results, cfg, tmp, skip_corrupt)
        rows = [r for plan in plans for r in run_rows(plan, k_out)]
        df = frame_table(rows)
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
    """Target counts per split x condition beside the published ones of the setting's protocol."""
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
    stream = execute(tasks, state, workers, progress)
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
