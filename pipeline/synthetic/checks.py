"""Figures that measure the written synthetic trees against their own exact ground truth.

* ``warp``: frame t+1 warped into frame t with the GT depth of t and the GT relative pose reproduces
  frame t (mean absolute error over valid, in-view pixels, intensities in [0, 1]); the same error
  without warping is given beside it as the scale of what warping removes.  Images are read back
  from the raw files through the same readers real data uses.
* ``robotcar_reader``: the RobotCar reader path (GBRG demosaic + LUT undistortion) against the
  undistorted render of the same frame (re-rendered: rendering is deterministic).
* ``nuscenes_devkit``: the official devkit's ``map_pointcloud_to_image`` against GT depth.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from pipeline.config import SynthConfig, build
from pipeline.data.depth_png import decode_depth_png
from pipeline.data.robotcar import raw as rc_raw
from pipeline.geometry.camera import inverse_warp
from pipeline.geometry.transforms import quat_wxyz_to_matrix, se3_inverse
from pipeline.synthetic import nuscenes_format as nf
from pipeline.synthetic import robotcar_writer
from pipeline.synthetic.generate import SUMMARY_FILE, make_plans
from pipeline.synthetic.nuscenes_check import devkit_projection_check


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
        # Pairs spread over the run: in the test chunk and in the training chunks.
        idx = np.unique(np.linspace(0, len(ts) - 2, pairs).astype(int))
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


def run_checks(root: Path, pairs: int = 6) -> dict:
    """All figures for a tree written by ``promptmono synth`` (its own params are read from the tree)."""
    summary = json.loads((root / SUMMARY_FILE).read_text())
    cfg = build(SynthConfig, summary["params"], "synth")
    rc = robotcar_checks(root, cfg, summary["profile"], summary["seed"], pairs)
    devkit = devkit_projection_check(root / "nuscenes")
    return {
        "profile": summary["profile"],
        "render_scale": summary["render_scale"],
        "warp_mae": {"robotcar": rc["warp"], "nuscenes": nuscenes_warp_checks(root, pairs)},
        "robotcar_reader_vs_render": rc["reader"],
        "nuscenes_devkit_projection": {
            k: devkit[k]
            for k in ("median_rel_error", "p90_rel_error", "n_points", "n_samples", "structure_ok", "verify_setup")
        },
    }
