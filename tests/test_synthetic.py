"""The synthetic world, end to end on the `tiny` profile: real files read back through real readers
(our RobotCar reader, the official nuScenes devkit) and measured against the exact ground truth."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.config import ConfigError, load_params
from pipeline.data.depth_png import decode_depth_png
from pipeline.data.robotcar import raw as rc_raw
from pipeline.geometry.camera import project, transform
from pipeline.geometry.geodesy import utm_to_wgs84
from pipeline.geometry.transforms import se3_inverse
from pipeline.synthetic import checks
from pipeline.synthetic.generate import generate
from tests.conftest import PARAMS

DAY, NIGHT = "2014-12-09-13-21-02", "2014-12-16-18-44-24"


def _tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != "preview.png"
    }


def test_robotcar_layout_and_counts(tiny_tree, tiny_summary):
    rc = tiny_tree / "robotcar"
    prof = load_params(PARAMS).synth.profiles["tiny"].robotcar
    for run in (DAY, NIGHT):
        ts = rc_raw.read_timestamps(rc / run / "stereo.timestamps")
        assert sorted(set(ts[:, 1])) == list(range(1, prof.chunks + 1))
        assert (np.bincount(ts[:, 1])[1:] == prof.frames_per_chunk).all()
        pngs = sorted(int(p.stem) for p in (rc / run / "stereo" / "left").glob("*.png"))
        assert pngs == sorted(ts[:, 0].tolist())
        raw = cv2.imread(str(rc / run / "stereo" / "left" / f"{pngs[0]}.png"), cv2.IMREAD_UNCHANGED)
        assert raw.shape == (960, 1280) and raw.dtype == np.uint8
        depth = decode_depth_png(rc / run / "synthetic_gt" / "depth" / f"{pngs[0]}.png")
        assert depth.shape == (960, 1280) and depth.dtype == np.float32
        assert (depth == 0).any() and (depth[depth > 0] < 170).all()  # sky is 0, the rest is metric
        lms = rc_raw.read_timestamps(rc / run / "lms_front.timestamps")
        assert lms[0, 0] < ts[0, 0] - 4e6 and lms[-1, 0] > ts[-1, 0] + 4e6  # covers a +-4 s GT window
        assert len(list((rc / run / "lms_front").glob("*.bin"))) == len(lms)
        ins = rc_raw.read_ins(rc / run / "gps" / "ins.csv")
        assert ins.timestamps[0] < lms[0, 0] and ins.timestamps[-1] > lms[-1, 0]  # poses bracket scans
        vo = rc_raw.read_vo(rc / run / "vo" / "vo.csv")
        vo_times = np.concatenate([vo.destination_timestamps[:1], vo.source_timestamps])
        # Real VO covers the whole run: it brackets every laser scan, and its rows are stereo frame times.
        assert vo_times[0] < lms[0, 0] and vo_times[-1] > lms[-1, 0]
        assert vo_times[0] >= ins.timestamps[0] and vo_times[-1] <= ins.timestamps[-1]
        assert np.isin(ts[:, 0], vo_times).all()
        assert np.all(np.diff(vo_times) == pytest.approx(1e6 / prof.camera_hz, abs=1))
        # latitude/longitude are the WGS84 coordinates of northing/easting (UTM 30U, Oxford)
        table = np.genfromtxt(rc / run / "gps" / "ins.csv", delimiter=",", skip_header=1, usecols=(2, 3, 4, 5, 6, 7))
        lat, lon = utm_to_wgs84(table[:, 3], table[:, 4], 30)
        assert np.abs(table[:, 0] - lat).max() < 1e-6 and np.abs(table[:, 1] - lon).max() < 1e-6
        assert np.all((51.7 < table[:, 0]) & (table[:, 0] < 51.8) & (-1.3 < table[:, 1]) & (table[:, 1] < -1.2))
        assert table[:, 2] == pytest.approx(-table[:, 5])  # altitude = -down
    model = rc_raw.read_camera_model(rc / "models")
    assert model.fx == pytest.approx(983.044006)
    assert (rc / "models" / "stereo_wide_left_distortion_lut.bin").stat().st_size == 19_660_800
    for name in ("stereo", "lms_front", "ins"):
        rc_raw.read_extrinsics(rc / "extrinsics" / f"{name}.txt")
    assert tiny_summary["robotcar"][NIGHT]["condition"] == "night"


def test_robotcar_motion_is_urban_driving(tiny_tree):
    from pipeline.synthetic.robotcar_writer import plan_robotcar

    cfg = load_params(PARAMS).synth
    road = plan_robotcar(cfg, cfg.selected("tiny"), cfg.seed).street.road
    poses = checks._read_poses_csv(tiny_tree / "robotcar" / DAY / "synthetic_gt" / "poses.csv")
    ts = np.array(sorted(poses))
    centres = np.stack([poses[t][:3, 3] for t in ts])
    speed = np.linalg.norm(np.diff(centres, axis=0), axis=1) / (np.diff(ts) / 1e6)
    assert speed.min() >= 4.9 and speed.max() <= 15.1
    # camera 1.5 m above the sloped road (pitch moves it by a few centimetres)
    assert np.allclose(centres[:, 2] - road.height(centres[:, 0]), 1.5, atol=0.1)
    # camera axes: z (optical axis) horizontal-ish and forward along the motion
    forward = np.stack([poses[t][:3, 2] for t in ts[:-1]])
    motion = np.diff(centres, axis=0) / np.linalg.norm(np.diff(centres, axis=0), axis=1, keepdims=True)
    assert (np.einsum("ij,ij->i", forward, motion) > 0.99).all()


def test_test_chunks_revisit_the_streets_from_other_poses_with_other_cars(tiny_tree):
    """The night test chunk drives the day test chunk's street stretch (same buildings), from other poses
    (its own speed and lane wander), with other parked cars: its depth differs, its street does not."""
    rc = tiny_tree / "robotcar"
    day = checks._read_poses_csv(rc / DAY / "synthetic_gt" / "poses.csv")
    night = checks._read_poses_csv(rc / NIGHT / "synthetic_gt" / "poses.csv")
    tsd = rc_raw.read_timestamps(rc / DAY / "stereo.timestamps")
    tsn = rc_raw.read_timestamps(rc / NIGHT / "stereo.timestamps")
    last = tsd[:, 1].max()
    d6, n6 = tsd[tsd[:, 1] == last, 0], tsn[tsn[:, 1] == last, 0]
    gaps = [np.linalg.norm(day[a][:3, 3] - night[b][:3, 3]) for a, b in zip(d6, n6)]
    assert 0 < gaps[0] < 1.5 and max(gaps) < 5.0  # the same street stretch, not the same poses
    depth_day = decode_depth_png(rc / DAY / "synthetic_gt" / "depth" / f"{d6[0]}.png")
    depth_night = decode_depth_png(rc / NIGHT / "synthetic_gt" / "depth" / f"{n6[0]}.png")
    assert not np.array_equal(depth_day, depth_night)
    day_img = rc_raw.load_stereo_image(rc / DAY / "stereo" / "left" / f"{d6[0]}.png", None, None)
    night_img = rc_raw.load_stereo_image(rc / NIGHT / "stereo" / "left" / f"{n6[0]}.png", None, None)
    assert day_img.mean() > 1.5 * night_img.mean()  # ...and they look different


def test_default_plan_drives_the_runs_apart_on_one_route():
    """Without rendering: in the default profile the runs' training poses differ by metres, and each test
    stretch starts at the same place of the route in both runs (within one frame of driving)."""
    from pipeline.synthetic.robotcar_writer import camera_pose, plan_robotcar

    cfg = load_params(PARAMS).synth
    plan = plan_robotcar(cfg, cfg.selected("default"), cfg.seed)
    day, night = plan.runs
    gap = np.array([
        np.linalg.norm(camera_pose(plan, day, a)[:3, 3] - camera_pose(plan, night, b)[:3, 3])
        for a, b in zip(day.frame_us, night.frame_us)
    ])
    assert np.median(gap[day.frame_stretch < 0]) > 3.0
    stretches = cfg.selected("default").robotcar.test_stretches
    start_gap = gap[[np.flatnonzero(day.frame_stretch == k)[0] for k in range(stretches)]]
    assert (start_gap > 0).all() and (start_gap < cfg.drive.speed_mps[1] / 16.0 + 0.6).all()
    assert day.frame_stretch.max() == night.frame_stretch.max() == stretches - 1 >= 3
    assert (np.diff(plan.test_stretch_x) >= 100.0).all()


def test_nuscenes_loads_in_the_official_devkit_with_splits_and_conditions(tiny_tree):
    from nuscenes.nuscenes import NuScenes
    from nuscenes.utils.splits import create_splits_scenes

    nusc = NuScenes("v1.0-trainval", str(tiny_tree / "nuscenes"), verbose=False)
    splits = create_splits_scenes()
    seen = set()
    for scene in nusc.scene:
        split = "train" if scene["name"] in splits["train"] else "val" if scene["name"] in splits["val"] else None
        d = scene["description"].lower()
        condition = "night" if "night" in d else "day-rain" if "rain" in d else "day-clear"
        seen.add((split, condition))
    assert seen == {(s, c) for s in ("train", "val") for c in ("day-clear", "night", "day-rain")}
    sample = nusc.sample[0]
    cam = nusc.get("sample_data", sample["data"]["CAM_FRONT"])
    assert (cam["width"], cam["height"]) == (1600, 900) and cam["is_key_frame"]
    pts = np.fromfile(
        tiny_tree / "nuscenes" / nusc.get("sample_data", sample["data"]["LIDAR_TOP"])["filename"], dtype=np.float32
    ).reshape(-1, 5)
    assert len(pts) > 1000 and set(np.unique(pts[:, 4])) <= set(range(32))


def test_nuscenes_val_scenes_share_streets_not_poses_across_conditions(tiny_tree):
    ns = tiny_tree / "nuscenes"
    scenes = {s["name"]: s for s in json.loads((ns / "synthetic_gt" / "scenes.json").read_text())["scenes"]}
    val = [s for s in scenes.values() if s["split"] == "val"]
    assert len({s["metadata"]["street"] for s in val}) == 1 and len(val) == 3
    assert len({s["metadata"]["world_seed"] for s in val}) == 1 and len({s["metadata"]["drive_id"] for s in val}) == 3
    ego = {r["token"]: r for r in json.loads((ns / "v1.0-trainval" / "ego_pose.json").read_text())}
    sd = json.loads((ns / "v1.0-trainval" / "sample_data.json").read_text())
    log_scene = {s["log_name"]: s["name"] for s in val}
    per_scene = {}
    for r in sd:
        log = Path(r["filename"]).name.split("__")[0]
        if log in log_scene and "CAM_FRONT" in r["filename"]:
            per_scene.setdefault(log_scene[log], []).append(r)
    series = [sorted(v, key=lambda r: r["timestamp"]) for v in per_scene.values()]
    first = [np.array(ego[s[0]["ego_pose_token"]]["translation"]) for s in series]
    assert all(0 < np.linalg.norm(f - first[0]) < 3.0 for f in first[1:])  # same place, other poses
    assert all(ego[r["ego_pose_token"]]["translation"][2] == 0.0 for s in series for r in s)  # as nuScenes records
    assert not np.array_equal(
        decode_depth_png(ns / "synthetic_gt" / "depth" / f"{series[0][0]['token']}.png"),
        decode_depth_png(ns / "synthetic_gt" / "depth" / f"{series[1][0]['token']}.png"),
    )


@pytest.fixture(scope="module")
def tiny_checks(tiny_tree):
    return checks.run_checks(tiny_tree, pairs=3)


def test_check_figures_do_not_depend_on_the_worker_count(tiny_tree, tiny_checks):
    # the parts run whole on spawned workers; the report is the serial one, key for key
    assert checks.run_checks(tiny_tree, pairs=3, workers=2) == tiny_checks


def test_figures_against_ground_truth(tiny_checks):
    """The yardsticks on the tiny tree: warping, devkit projection, reader recovery."""
    report = tiny_checks
    warp = report["warp_mae"]
    assert warp["robotcar"]["day-clear"]["warped_mae"] < 0.03
    assert warp["nuscenes"]["day-clear"]["warped_mae"] < 0.03
    for ds in ("robotcar", "nuscenes"):
        for cond, w in warp[ds].items():
            assert w["warped_mae"] < w["unwarped_mae"] or cond == "night", (ds, cond, w)
        # night breaks photometric constancy (moving headlights, noise): warping cannot fix it
        assert warp[ds]["night"]["warped_mae"] > warp[ds]["day-clear"]["warped_mae"]
    dk = report["nuscenes_devkit_projection"]
    assert dk["structure_ok"] and dk["verify_setup"] == "devkit"
    assert dk["median_rel_error"] < 0.01 and dk["n_points"] > 1000
    assert report["robotcar_reader_vs_render"]["day-clear"]["mae"] < 0.01


def test_lms_front_scans_agree_with_the_depth_ground_truth(tiny_tree):
    """Scans swept +-1 s with INS poses and the real extrinsics, projected into a test frame."""
    rc = tiny_tree / "robotcar"
    run = rc / DAY
    model = rc_raw.read_camera_model(rc / "models")
    g_vehicle_laser = rc_raw.read_extrinsics(rc / "extrinsics" / "lms_front.txt")
    g_vehicle_ins = rc_raw.read_extrinsics(rc / "extrinsics" / "ins.txt")
    ins = rc_raw.read_ins(run / "gps" / "ins.csv")
    ts = rc_raw.read_timestamps(run / "stereo.timestamps")
    t_img = int(ts[ts[:, 1] == ts[:, 1].max()][1, 0])
    lms = rc_raw.read_timestamps(run / "lms_front.timestamps")[:, 0]
    window = lms[(lms >= t_img - 1_000_000) & (lms <= t_img + 1_000_000)]
    poses = rc_raw.interpolate_poses(ins.timestamps, ins.poses, np.concatenate([[t_img], window]))
    vehicle = poses @ se3_inverse(g_vehicle_ins)  # T_ned_vehicle
    cam_from_ned = se3_inverse(vehicle[0] @ model.G_camera_image)
    pts = []
    for k, t in enumerate(window):
        scan = rc_raw.read_lms_scan(run / "lms_front" / f"{t}.bin")
        xyz = np.stack([scan[:, 0], scan[:, 1], np.zeros(len(scan))], -1)
        pts.append(transform(cam_from_ned @ vehicle[k + 1] @ g_vehicle_laser, xyz))
    pts = np.concatenate(pts)
    u, v, z = project(pts, model.K)
    ok = (z > 1) & (u >= 0) & (u <= 1279) & (v >= 0) & (v <= 959)
    gt = decode_depth_png(run / "synthetic_gt" / "depth" / f"{t_img}.png")[
        np.rint(v[ok]).astype(int), np.rint(u[ok]).astype(int)
    ]
    rel = np.abs(gt - z[ok])[gt > 0] / gt[gt > 0]
    assert ok.sum() > 500
    assert np.median(rel) < 0.02


def test_same_seed_gives_byte_identical_trees_whatever_the_worker_count(tiny_tree, tmp_path):
    cfg = load_params(PARAMS).synth
    again = tmp_path / "again"
    generate(cfg, again, "tiny", seed=cfg.seed, workers=1, progress=False)
    assert _tree_digest(again) == _tree_digest(tiny_tree)


def test_other_seed_gives_another_world(tmp_path):
    cfg = load_params(
        PARAMS,
        [
            "synth.profiles.tiny.robotcar.frames_per_chunk=1",
            "synth.profiles.tiny.nuscenes.scenes_per_condition={train: 1, val: 0}",
        ],
    ).synth
    a = generate(cfg, tmp_path / "a", "tiny", seed=1, workers=2, progress=False)
    assert a["seed"] == 1
    da = decode_depth_png(next((tmp_path / "a" / "robotcar" / DAY / "synthetic_gt" / "depth").glob("*.png")))
    generate(cfg, tmp_path / "b", "tiny", seed=2, workers=2, progress=False)
    db = decode_depth_png(next((tmp_path / "b" / "robotcar" / DAY / "synthetic_gt" / "depth").glob("*.png")))
    assert not np.array_equal(da, db)


def test_failure_leaves_nothing_half_written(tmp_path, monkeypatch):
    from pipeline.synthetic import robotcar_writer

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(robotcar_writer, "write_frame", boom)
    cfg = load_params(PARAMS).synth
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("previous result")
    with pytest.raises(RuntimeError, match="disk full"):
        generate(cfg, out, "tiny", workers=1, progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no partial directory left beside it
    assert (out / "keep.txt").read_text() == "previous result"


def test_preview_contact_sheet(tiny_tree):
    sheet = cv2.imread(str(tiny_tree / "preview.png"))
    assert sheet.shape == (3 * 270, 4 * 480, 3)
    rows = [sheet[i * 270 : (i + 1) * 270, :480] for i in range(3)]
    assert rows[0].mean() > rows[1].mean() + 20  # day is brighter than night


def test_a_longer_test_chunk_in_stretches_keeps_the_training_chunks():
    """synth robotcar.test_frames / test_stretches: the last chunk gets its own length, cut into stretches of
    the route at least test_stretch_gap_m apart; each stretch is continuous on the camera clock and has laser
    scans lidar_margin_s before and after it; the gaps between them have none."""
    import dataclasses

    from pipeline.config.synth import RobotCarSynthConfig
    from pipeline.synthetic.robotcar_writer import plan_robotcar

    params = load_params(PARAMS).synth
    base = params.profiles["tiny"]
    profile = dataclasses.replace(base, robotcar=dataclasses.replace(
        base.robotcar, chunks=4, frames_per_chunk=3, test_frames=7, test_stretches=3, test_stretch_gap_m=120.0))
    plan = plan_robotcar(params, profile, 0)
    frame_us = 1e6 / profile.robotcar.camera_hz
    margin = profile.robotcar.lidar_margin_s * 1e6
    for run in plan.runs:
        assert np.bincount(run.frame_chunk)[1:].tolist() == [3, 3, 3, 7]
        assert np.bincount(run.frame_stretch + 1).tolist() == [9, 3, 2, 2]
        for k in range(3):
            t = run.frame_us[run.frame_stretch == k]
            assert np.allclose(np.diff(t), frame_us, atol=1)
            scans = run.lidar_us[(run.lidar_us > t[0] - margin - 1e5) & (run.lidar_us < t[-1] + margin + 1e5)]
            assert scans[0] <= t[0] - margin + 2e4 and scans[-1] >= t[-1] + margin - 2e4
        starts = [run.frame_us[run.frame_stretch == k][0] for k in range(3)]
        ends = [run.frame_us[run.frame_stretch == k][-1] for k in range(3)]
        for e, s in zip(ends, starts[1:]):  # no scans in the unrendered driving between stretches
            assert not ((run.lidar_us > e + margin + 1e5) & (run.lidar_us < s - margin - 1e5)).any()
    assert (np.diff(plan.test_stretch_x) >= 120.0).all()
    with pytest.raises(ConfigError):
        RobotCarSynthConfig(test_frames=0)
    with pytest.raises(ConfigError):
        RobotCarSynthConfig(test_frames=2, test_stretches=3)
