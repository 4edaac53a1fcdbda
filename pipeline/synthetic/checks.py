"""Figures that measure the written synthetic trees against their own exact ground truth.

* ``warp``: frame t+1 warped into frame t with the GT depth of t and the GT relative pose reproduces
  frame t (mean absolute error over valid, in-view pixels, intensities in [0, 1]); the same error
  without warping is given beside it as the scale of what warping removes.  Images are read back
  from the raw files through the same readers real data uses.
* ``robotcar_reader``: the RobotCar reader path (GBRG demosaic + LUT undistortion) against the
  undistorted render of the same frame (re-rendered: rendering is deterministic).
* ``nuscenes_devkit``: the official devkit's ``map_pointcloud_to_image`` against GT depth.
* ``realism``: how hard the world is (:mod:`pipeline.synthetic.realism` defines every figure): per dataset,
  on paired renders of ``realism.check_frames`` frames (:mod:`pipeline.synthetic.paired`, rendered from the
  plans, not read from the tree) the lookup-table R^2 of each condition from day, the night pixels below
  SNR 1 and the night frames with saturated glare; from the renderer's decomposition the day pixels without
  direct sun and the rain road pixels dominated by the reflection; on the tree's dense GT depth (``synthetic_gt``) the
  spread of the test frames' 90th-percentile depth and the leave-one-cluster-out mean-depth prior.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from pipeline.config import SOURCE_CONDITION, RealismConfig, SynthConfig, build
from pipeline.data.depth_png import decode_depth_png
from pipeline.data.robotcar import raw as rc_raw
from pipeline.data.stretches import stretch_indices
from pipeline.geometry.camera import inverse_warp
from pipeline.geometry.transforms import quat_wxyz_to_matrix, se3_inverse
from pipeline.synthetic import nuscenes_format as nf
from pipeline.synthetic import paired, robotcar_writer
from pipeline.synthetic import realism as rz
from pipeline.synthetic.generate import SUMMARY_FILE, Plans, make_plans
from pipeline.synthetic.nuscenes_check import devkit_projection_check
from pipeline.utils.workers import map_unordered


def warp_error(
    target: np.ndarray,
    source: np.ndarray,
    depth: np.ndarray,
    k: np.ndarray,
    t_world_target: np.ndarray,
    t_world_source: np.ndarray,
) -> dict:
    """Mean |I_t - warp(I_s)| over valid pixels, and the unwarped |I_t - I_s| for scale."""
    warped, valid = inverse_warp(source, depth, k, k, se3_inverse(t_world_source) @ t_world_target)
    diff = np.abs(warped - target)[valid]
    return {
        "warped_mae": float(diff.mean()),
        "unwarped_mae": float(np.abs(source - target)[valid].mean()),
        "valid_fraction": float(valid.mean()),
    }


def _mean_dicts(rows: list[dict]) -> dict:
    return {k: round(float(np.mean([r[k] for r in rows])), 5) for k in rows[0]} | {"pairs": len(rows)}


def _read_poses_csv(path: Path) -> dict[int, np.ndarray]:
    lines = path.read_text().strip().splitlines()[1:]
    out = {}
    for line in lines:
        vals = line.split(",")
        out[int(vals[0])] = np.array([float(v) for v in vals[1:]]).reshape(4, 4)
    return out


def robotcar_checks(root: Path, cfg: SynthConfig, profile: str, seed: int, pairs: int) -> dict:
    rc = root / "robotcar"
    model = rc_raw.read_camera_model(rc / "models")
    map_x, map_y = rc_raw.read_distortion_lut(model.lut_path, 1280, 960)
    plans = make_plans(cfg, profile, seed)
    maps = robotcar_writer.distortion_maps(cfg.selected(profile))
    warp, reader = {}, {}
    for run in plans.robotcar.runs:
        poses = _read_poses_csv(rc / run.name / "synthetic_gt" / "poses.csv")
        ts = run.frame_us
        # Pairs spread over the run (test stretches and training chunks), each of two frames of one stretch:
        # the test chunk's stretches are separated by unrendered driving, so a pair never spans a gap.
        same_stretch = np.flatnonzero(run.frame_stretch[:-1] == run.frame_stretch[1:])
        idx = same_stretch[np.unique(np.linspace(0, len(same_stretch) - 1, pairs).astype(int))]
        rows = []
        for i in idx:
            t0, t1 = int(ts[i]), int(ts[i + 1])
            img0 = rc_raw.load_stereo_image(rc / run.name / "stereo" / "left" / f"{t0}.png", map_x, map_y) / 255.0
            img1 = rc_raw.load_stereo_image(rc / run.name / "stereo" / "left" / f"{t1}.png", map_x, map_y) / 255.0
            depth = decode_depth_png(rc / run.name / "synthetic_gt" / "depth" / f"{t0}.png")
            rows.append(
                warp_error(img0.astype(np.float32), img1.astype(np.float32), depth, model.K, poses[t0], poses[t1])
            )
        warp[run.condition] = _mean_dicts(rows)
        errs = []
        for i in idx[:3]:
            t = int(ts[i])
            render, _, _ = robotcar_writer.render_frame(plans.robotcar, run, t, maps)
            read = rc_raw.load_stereo_image(rc / run.name / "stereo" / "left" / f"{t}.png", map_x, map_y) / 255.0
            render8 = np.round(render * 255.0) / 255.0
            errs.append(np.abs(read - render8)[4:-4, 4:-4].mean())
        reader[run.condition] = {
            "mae": round(float(np.mean(errs)), 5),
            "psnr_db": round(float(-10 * np.log10(np.mean(np.square(errs)))), 2),
            "frames": len(errs),
        }
    return {"warp": warp, "reader": reader}


def _ns_pose(ego: dict, cs: dict) -> np.ndarray:
    def se3(rec):
        t = np.eye(4)
        t[:3, :3] = quat_wxyz_to_matrix(rec["rotation"])
        t[:3, 3] = rec["translation"]
        return t

    return se3(ego) @ se3(cs)


def nuscenes_warp_checks(root: Path, pairs: int) -> dict:
    ns = root / "nuscenes"
    tables = {
        name: json.loads((ns / nf.DEFAULT_VERSION / f"{name}.json").read_text())
        for name in ("sample_data", "ego_pose", "calibrated_sensor", "sample", "scene")
    }
    ego = {r["token"]: r for r in tables["ego_pose"]}
    cs = {r["token"]: r for r in tables["calibrated_sensor"]}
    sd = {r["token"]: r for r in tables["sample_data"]}
    sample_scene = {r["token"]: r["scene_token"] for r in tables["sample"]}
    scenes = {s["name"]: s for s in json.loads((ns / nf.SCENES_JSON).read_text())["scenes"]}
    scene_by_token = {r["token"]: r["name"] for r in tables["scene"]}
    by_condition: dict[str, list[dict]] = {}
    cams = sorted(
        (r for r in sd.values() if r["filename"].startswith(("samples/CAM_FRONT", "sweeps/CAM_FRONT")) and r["next"]),
        key=lambda r: r["timestamp"],
    )
    per_condition_targets: dict[str, list[dict]] = {}
    for r in cams:
        info = scenes[scene_by_token[sample_scene[r["sample_token"]]]]
        if info["split"] == "val":
            per_condition_targets.setdefault(info["condition"], []).append(r)
    for condition, rows in sorted(per_condition_targets.items()):
        pick = [rows[i] for i in np.unique(np.linspace(0, len(rows) - 1, pairs).astype(int))]
        out = []
        for r in pick:
            s = sd[r["next"]]
            img0 = cv2.imread(str(ns / r["filename"]))[..., ::-1] / 255.0
            img1 = cv2.imread(str(ns / s["filename"]))[..., ::-1] / 255.0
            depth = decode_depth_png(ns / nf.depth_filename(r["token"]))
            k = np.asarray(cs[r["calibrated_sensor_token"]]["camera_intrinsic"])
            out.append(
                warp_error(
                    img0.astype(np.float32),
                    img1.astype(np.float32),
                    depth,
                    k,
                    _ns_pose(ego[r["ego_pose_token"]], cs[r["calibrated_sensor_token"]]),
                    _ns_pose(ego[s["ego_pose_token"]], cs[s["calibrated_sensor_token"]]),
                )
            )
        by_condition[condition] = _mean_dicts(out)
    return by_condition


#: figure key of a target condition in the lookup figures
CONDITION_FIGURE = {"night": "night", "day-rain": "rain"}
def appearance_figures(plans: Plans, twin: Plans, refs: list[paired.FrameRef]) -> dict:
    """Lookup R^2 of every target condition from day; night SNR and glare (renders quantised to 8 bits)."""
    dataset = refs[0].dataset
    maps = robotcar_writer.distortion_maps(plans.robotcar.profile) if dataset == "robotcar" else None
    folds = rz.halves([r.group for r in refs])
    day = [rz.quantise_8bit(paired.render(plans, r, SOURCE_CONDITION, maps).rgb) for r in refs]
    out: dict = {"frames": len(refs), "folds": [int((folds == k).sum()) for k in (0, 1)]}
    for condition in paired.dataset_conditions(plans, dataset)[1:]:
        if condition == "night":
            pairs = [paired.render_pair(plans, twin, r, condition, maps) for r in refs]
            target = [rz.quantise_8bit(a.rgb) for a, _ in pairs]
            out["night_low_snr_fraction"] = round(rz.low_snr_fraction(
                [(t, rz.quantise_8bit(b.rgb)) for t, (_, b) in zip(target, pairs)], [a.depth for a, _ in pairs]), 4)
            out["night_glare_frame_fraction"] = round(rz.glare_frame_fraction(
                [np.round(t * rz.FULL_SCALE).astype(np.uint8) for t in target]), 4)
        else:
            target = [rz.quantise_8bit(paired.render(plans, r, condition, maps).rgb) for r in refs]
        out[f"{CONDITION_FIGURE.get(condition, condition)}_from_day_lookup_r2"] = round(
            rz.lookup_r2(day, target, folds), 4)
    return out | decomposition_figures(plans, refs)


def decomposition_figures(plans: Plans, refs: list[paired.FrameRef]) -> dict:
    """From the renderer's decomposition: day pixels without direct sun, night pixels below SNR 1 in the
    light (the renderer's expected SNR of linear luminance), rain road pixels dominated by the reflection."""
    day = [paired.render_diagnostics(plans, r, SOURCE_CONDITION) for r in refs]
    night = [paired.render_diagnostics(plans, r, "night") for r in refs]
    out = {
        "day_no_direct_sun_fraction": round(rz.no_direct_sun_fraction(
            [d.aux["sun_lux"] for d in day], [paired.resized_mask(d.depth, d.aux["sun_lux"]) for d in day]), 4),
        "day_cast_shadow_fraction": round(rz.cast_shadow_fraction(
            [d.aux["sun_lux"] for d in day], [d.aux["sun_facing"] for d in day],
            [paired.resized_mask(d.depth, d.aux["sun_lux"]) for d in day]), 4),
        "night_low_snr_fraction_renderer_linear": round(rz.fraction_below(
            [n.aux["snr"] for n in night], [n.depth > 0 for n in night]), 4),
    }
    if "day-rain" in paired.dataset_conditions(plans, refs[0].dataset):
        rain = [paired.render_diagnostics(plans, r, "day-rain") for r in refs]
        out["rain_reflection_dominated_fraction"] = round(rz.reflection_dominated_fraction(
            [w.aux["reflection_share"] for w in rain],
            [w.aux["road"] & paired.resized_mask(w.depth, w.aux["road"]) for w in rain]), 4)
    return out


def _evenly(items: list, count: int) -> list:
    return [items[i] for i in np.unique(np.linspace(0, len(items) - 1, min(count, len(items))).round().astype(int))]


def _depth_figures(depths: list[np.ndarray], clusters: list, test: list[np.ndarray], cap_m: float,
                   rcfg: RealismConfig, unit: str) -> dict:
    prior, scored = rz.prior_abs_rel(depths, clusters, rcfg.prior_cell_px, cap_m)
    return {
        "p90_depth_cv_test_dense_gt": round(rz.p90_depth_cv(test), 4),
        "test_depth_frames": len(test),
        f"prior_abs_rel_{int(cap_m)}m_dense_gt": None if prior is None else round(prior, 4),
        "prior": {"frames": len(depths), "frames_scored": scored, "clusters": len(set(clusters)),
                  "cluster": unit, "cell_px": rcfg.prior_cell_px},
    }


def robotcar_depth_figures(root: Path, plans: Plans, rcfg: RealismConfig) -> dict:
    """Depth spread of the day run's test chunk; the leave-one-stretch-out prior over the whole day run."""
    run = plans.robotcar.runs[paired.robotcar_check_frames(plans, 1)[0].index]
    folder = root / "robotcar" / run.name / "synthetic_gt"
    poses = _read_poses_csv(folder / "poses.csv")
    ts = [int(t) for t in run.frame_us]
    # the evaluation's own cut (pipeline/data/stretches.py); every synthetic frame has a pose
    stretch = stretch_indices(ts, [poses[t][:3, 3] for t in ts], rcfg.prior_stretch_m, fallback_frames=1)
    picked = _evenly(list(range(len(ts))), rcfg.depth_frames)
    depths = [decode_depth_png(folder / "depth" / f"{ts[i]}.png") for i in picked]
    test_idx = [i for i in range(len(ts)) if run.frame_chunk[i] == run.frame_chunk.max()]
    test = [decode_depth_png(folder / "depth" / f"{ts[i]}.png") for i in _evenly(test_idx, rcfg.depth_frames)]
    return _depth_figures(depths, [int(stretch[i]) for i in picked], test, rcfg.prior_cap_m["robotcar"], rcfg,
                          f"stretch of {rcfg.prior_stretch_m:g} m of the day run")


def nuscenes_depth_figures(root: Path, plans: Plans, rcfg: RealismConfig) -> dict:
    """Depth spread of the day-clear val keyframes; the leave-one-scene-out prior over the keyframes of one
    scene per street (scenes of one street would see the same geometry)."""
    ns = root / "nuscenes"
    tables = {n: json.loads((ns / nf.DEFAULT_VERSION / f"{n}.json").read_text()) for n in ("sample_data", "sample",
                                                                                           "scene")}
    scene_of_sample = {r["token"]: r["scene_token"] for r in tables["sample"]}
    name_of_scene = {r["token"]: r["name"] for r in tables["scene"]}
    keyframes: dict[str, list[str]] = {}
    for r in sorted(tables["sample_data"], key=lambda r: r["timestamp"]):
        if r["filename"].startswith("samples/CAM_FRONT"):
            keyframes.setdefault(name_of_scene[scene_of_sample[r["sample_token"]]], []).append(r["token"])
    scenes = plans.nuscenes.scenes
    streets = [scenes[i].spec.name for i in paired.street_scenes(plans)]
    items = [(s, tok) for s in streets for tok in keyframes.get(s, [])]
    items = _evenly(items, rcfg.depth_frames)
    depths = [decode_depth_png(ns / nf.depth_filename(tok)) for _, tok in items]
    val = [e.spec.name for e in scenes if e.spec.split == "val" and e.spec.condition == SOURCE_CONDITION]
    test_items = _evenly([tok for s in val for tok in keyframes.get(s, [])], rcfg.depth_frames)
    test = [decode_depth_png(ns / nf.depth_filename(tok)) for tok in test_items]
    return _depth_figures(depths, [s for s, _ in items], test, rcfg.prior_cap_m["nuscenes"], rcfg,
                          "scene (one per street)")


def dataset_realism(root: Path, cfg: SynthConfig, profile: str, seed: int, rcfg: RealismConfig,
                    dataset: str) -> dict:
    """One dataset's entry of the ``realism`` block (module docstring)."""
    plans = make_plans(cfg, profile, seed)
    if dataset == "robotcar":
        refs, depth = paired.robotcar_check_frames(plans, rcfg.check_frames), robotcar_depth_figures
    else:
        refs, depth = paired.nuscenes_check_frames(plans, rcfg.check_frames), nuscenes_depth_figures
    return appearance_figures(plans, paired.noise_twin(plans), refs) | depth(root, plans, rcfg)


#: the independent parts of the checks, the costliest first (each one runs whole on one worker)
PARTS = ("realism/robotcar", "realism/nuscenes", "warp+reader/robotcar", "warp/nuscenes", "devkit/nuscenes")


def run_part(task: tuple) -> tuple[str, dict]:
    """``(part, figures)`` of one of :data:`PARTS`; ``task`` = (part, root, cfg, profile, seed, pairs, rcfg)."""
    part, root, cfg, profile, seed, pairs, rcfg = task
    if part.startswith("realism/"):
        return part, dataset_realism(root, cfg, profile, seed, rcfg, part.split("/")[1])
    if part == "warp+reader/robotcar":
        return part, robotcar_checks(root, cfg, profile, seed, pairs)
    if part == "warp/nuscenes":
        return part, nuscenes_warp_checks(root, pairs)
    if part == "devkit/nuscenes":
        return part, devkit_projection_check(root / "nuscenes")
    raise ValueError(f"unknown check part {part!r}; parts: {', '.join(PARTS)}")


def _init_worker() -> None:
    cv2.setNumThreads(1)


def run_checks(root: Path, pairs: int = 6, rcfg: RealismConfig | None = None, workers: int = 1) -> dict:
    """All figures for a tree written by ``promptmono synth`` (its own params are read from the tree), its
    :data:`PARTS` on ``workers`` processes (the figures do not depend on the count)."""
    summary = json.loads((root / SUMMARY_FILE).read_text())
    cfg = build(SynthConfig, summary["params"], "synth")
    tasks = [(part, root, cfg, summary["profile"], summary["seed"], pairs, rcfg or RealismConfig()) for part in PARTS]
    if workers > 1:
        figures = dict(map_unordered(run_part, tasks, workers, what="synth-check", initializer=_init_worker))
    else:
        figures = dict(run_part(task) for task in tasks)
    devkit = figures["devkit/nuscenes"]
    return {
        "profile": summary["profile"],
        "render_scale": summary["render_scale"],
        "warp_mae": {"robotcar": figures["warp+reader/robotcar"]["warp"], "nuscenes": figures["warp/nuscenes"]},
        "robotcar_reader_vs_render": figures["warp+reader/robotcar"]["reader"],
        "nuscenes_devkit_projection": {
            k: devkit[k]
            for k in ("median_rel_error", "p90_rel_error", "n_points", "n_samples", "structure_ok", "verify_setup")
        },
        "realism": {"robotcar": figures["realism/robotcar"], "nuscenes": figures["realism/nuscenes"],
                    "definitions": "pipeline/synthetic/realism.py"},
    }
