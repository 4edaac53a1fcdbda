"""The nuScenes writer against the official devkit, on a hand-made analytic scene (no renderer).

The world: a flat ground plane z = 0 and one infinite wall x = WALL_X (global frame). The ego drives
straight at 8 m/s with a 15 deg heading, so the wall is slanted in the image and ego motion between
the lidar and camera instants matters. Camera depth maps (full 1600x900) and lidar points (HDL-32E
beams) are both exact ray-plane intersections, so the devkit projection must reproduce the stored
depth up to the sub-pixel rounding of the lookup.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.data.depth_png import decode_depth_png
from pipeline.geometry.transforms import quat_wxyz_to_matrix, rot_z
from pipeline.synthetic import nuscenes_format as nf
from pipeline.synthetic.nuscenes_check import devkit_projection_check

SPEED_MPS = 8.0
HEADING_RAD = np.deg2rad(15.0)
START_XY = (300.0, 200.0)  # global position of the ego at START_US
WALL_X = START_XY[0] + 20.0  # the wall plane x = WALL_X
START_US = 1_532_402_927_000_000
LIDAR_OFFSET_US = 20_000  # camera keyframes 20 ms after the lidar: ego motion must be compensated
LIDAR_MAX_RANGE_M = 100.0
AZIMUTH_STEPS = 360
PLANES = ((np.array([0.0, 0.0, 1.0]), 0.0), (np.array([1.0, 0.0, 0.0]), WALL_X))  # (normal n, offset c): n.p = c


def ego_pose(t_us: int) -> np.ndarray:
    """T_global_ego at time ``t_us`` for the straight constant-speed drive."""
    s = SPEED_MPS * (t_us - START_US) / nf.US_PER_S
    pose = np.eye(4)
    pose[:3, :3] = rot_z(HEADING_RAD)
    pose[:3, 3] = (START_XY[0] + s * np.cos(HEADING_RAD), START_XY[1] + s * np.sin(HEADING_RAD), 0.0)
    return pose


def ray_hit(origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Smallest positive ray parameter over PLANES for ``origin + t dirs`` (inf where nothing is hit)."""
    best = np.full(dirs.shape[0], np.inf)
    for n, c in PLANES:
        nd = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (c - origin @ n) / nd
        best = np.where((t > 0) & np.isfinite(t), np.minimum(best, t), best)
    return best


def analytic_depth(t_global_cam: np.ndarray, k: np.ndarray) -> np.ndarray:
    """z-depth (float32, 900x1600) at every pixel centre; rays have camera z = 1, so t is the z-depth."""
    u, v = np.meshgrid(np.arange(nf.IMAGE_WIDTH, dtype=np.float64), np.arange(nf.IMAGE_HEIGHT, dtype=np.float64))
    rays_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1).reshape(-1, 3)
    t = ray_hit(t_global_cam[:3, 3], rays_cam @ t_global_cam[:3, :3].T)
    return np.where(np.isfinite(t), t, 0.0).reshape(nf.IMAGE_HEIGHT, nf.IMAGE_WIDTH).astype(np.float32)


def analytic_lidar(t_global_lidar: np.ndarray) -> np.ndarray:
    """(N, 5) points in the LIDAR_TOP frame: HDL-32E beams intersected with PLANES within range."""
    dirs, ring = nf.hdl32e_beam_directions(AZIMUTH_STEPS)
    t = ray_hit(t_global_lidar[:3, 3], dirs @ t_global_lidar[:3, :3].T)
    keep = t <= LIDAR_MAX_RANGE_M
    xyz = dirs[keep] * t[keep, None]
    intensity = np.full((xyz.shape[0], 1), 100.0)
    return np.hstack([xyz, intensity, ring[keep, None]]).astype(np.float32)


def image_from_depth(depth: np.ndarray) -> np.ndarray:
    """A cheap RGB picture of the depth map (content is irrelevant to the format)."""
    g = np.clip(depth * 8.0, 0, 255).astype(np.uint8)
    return np.stack([g, 255 - g, np.full_like(g, 128)], -1)


def scene_specs() -> list[nf.SceneSpec]:
    """Scene A (train, day): 2 samples, 12 Hz camera (2 keyframes + 5 sweeps). Scene B (val, night):
    a custom 4 Hz camera plan with one sweep before the first keyframe."""
    train_name = nf.official_scene_names("train", 1)[0]
    val_name = nf.official_scene_names("val", 1, offset=3)[0]
    cam_a, lidar_a = nf.plan_timestamps(START_US + LIDAR_OFFSET_US, 2, lidar_offset_us=-LIDAR_OFFSET_US)
    start_b = START_US + nf.US_PER_S  # 1 s later: 8 m on, the wall is still ahead
    cam_b = tuple(start_b + k * 250_000 for k in range(-1, 3))
    lidar_b = (start_b, start_b + 500_000)
    common = dict(location="singapore-onenorth", date_captured="2018-07-24", vehicle="n015")
    return [
        nf.SceneSpec(
            name=train_name,
            description="Straight road, wall ahead",
            split="train",
            condition="day-clear",
            log_name="n015-2018-07-24-11-22-45+0800",
            camera_timestamps_us=cam_a,
            lidar_timestamps_us=lidar_a,
            metadata={"world_seed": 1, "trajectory_id": 0},
            **common,
        ),
        nf.SceneSpec(
            name=val_name,
            description="Night, after rain, wall ahead",
            split="val",
            condition="night",
            log_name="n015-2018-07-24-19-00-00+0800",
            camera_timestamps_us=cam_b,
            lidar_timestamps_us=lidar_b,
            metadata={"world_seed": 2, "trajectory_id": 1},
            **common,
        ),
    ]


@pytest.fixture(scope="module")
def frames():
    """Per scene: (spec, camera frames, lidar frames), computed once for the module."""
    out = []
    for spec in scene_specs():
        cams = []
        for ts in spec.camera_timestamps_us:
            depth = analytic_depth(ego_pose(ts) @ spec.T_ego_cam, spec.camera_intrinsic)
            cams.append(nf.CameraFrame(ts, ego_pose(ts), image_from_depth(depth), depth))
        lidars = [
            nf.LidarFrame(ts, ego_pose(ts), analytic_lidar(ego_pose(ts) @ spec.T_ego_lidar))
            for ts in spec.lidar_timestamps_us
        ]
        out.append((spec, cams, lidars))
    return out


def write_tree(root: Path, frames, reverse: bool = False) -> dict:
    """Write all scenes; ``reverse`` writes scenes and frames in the opposite order (same bytes expected)."""
    writer = nf.NuScenesWriter(root)
    order = list(reversed(frames)) if reverse else frames
    for spec, cams, lidars in order:
        writer.add_scene(spec)
        for cam in reversed(cams) if reverse else cams:
            writer.write_camera_frame(spec.name, cam)
        for lidar in lidars:
            writer.write_lidar_frame(spec.name, lidar)
    return writer.finalize(expected_scenes=[spec.name for spec, _, _ in frames])


@pytest.fixture(scope="module")
def tree(tmp_path_factory, frames) -> Path:
    root = tmp_path_factory.mktemp("nuscenes_a")
    write_tree(root, frames)
    return root


@pytest.fixture(scope="module")
def nusc(tree):
    from nuscenes.nuscenes import NuScenes

    return NuScenes(nf.DEFAULT_VERSION, str(tree), verbose=False)


def test_devkit_loads_all_tables(nusc, tree):
    for name in nf.TABLE_NAMES:
        assert (tree / nf.DEFAULT_VERSION / f"{name}.json").exists()
    assert len(nusc.scene) == 2 and len(nusc.sample) == 4
    assert len(nusc.sample_data) == 7 + 4 + 4  # camera frames A + B, lidar keyframes
    assert nusc.sample_annotation == [] and len(nusc.visibility) == 4
    assert all(len(m["log_tokens"]) == 2 for m in nusc.map)
    # get_sample_data needs width/height on cameras (B2)
    path, boxes, k = nusc.get_sample_data(nusc.sample[0]["data"]["CAM_FRONT"])
    assert Path(path).exists() and boxes == [] and np.allclose(k, nf.camera_intrinsic_matrix())


def test_chains(nusc):
    # hand-written expectations for scene A: camera frames 0..6, keyframes 0 and 6
    scene = next(s for s in nusc.scene if s["name"] == scene_specs()[0].name)
    s0 = nusc.get("sample", scene["first_sample_token"])
    s1 = nusc.get("sample", s0["next"])
    assert s1["token"] == scene["last_sample_token"] and s0["prev"] == "" and s1["next"] == ""
    assert scene["nbr_samples"] == 2
    cam = [nusc.get("sample_data", s0["data"]["CAM_FRONT"])]
    while cam[-1]["next"]:
        cam.append(nusc.get("sample_data", cam[-1]["next"]))
    assert [c["is_key_frame"] for c in cam] == [True] + [False] * 5 + [True]
    assert cam[0]["sample_token"] == s0["token"]
    assert all(c["sample_token"] == s1["token"] for c in cam[1:])  # sweeps point at the NEXT sample
    assert cam[-1]["token"] == s1["data"]["CAM_FRONT"]
    assert all(c["filename"].startswith("sweeps/") for c in cam[1:-1])
    lidar = nusc.get("sample_data", s0["data"]["LIDAR_TOP"])
    assert lidar["next"] == s1["data"]["LIDAR_TOP"] and lidar["timestamp"] == s0["timestamp"]
    # scene B: the sweep before the first keyframe points at the first sample
    scene_b = next(s for s in nusc.scene if s["name"] == scene_specs()[1].name)
    first_b = nusc.get("sample", scene_b["first_sample_token"])
    early = nusc.get("sample_data", nusc.get("sample_data", first_b["data"]["CAM_FRONT"])["prev"])
    assert not early["is_key_frame"] and early["sample_token"] == first_b["token"] and early["prev"] == ""


def test_official_splits_and_names():
    from nuscenes.utils.splits import create_splits_scenes

    splits = create_splits_scenes()
    a, b = scene_specs()
    assert a.name in splits["train"] and b.name in splits["val"]
    usable = [n for n in splits["train"] if nf.scene_id(n) not in nf.CAN_BUS_BLACKLIST_IDS]
    names = nf.official_scene_names("train", len(usable))
    assert sorted(usable) == names and not any(nf.is_can_bus_blacklisted(n) for n in names)
    assert nf.official_scene_names("val", 2, offset=1) == nf.official_scene_names("val", 3)[1:]
    with pytest.raises(ValueError):
        nf.official_scene_names("train", 700)


def test_projection_and_checks(tree):
    result = devkit_projection_check(tree)
    print(
        "\nprojection check:",
        {
            k: result[k]
            for k in (
                "median_rel_error",
                "p90_rel_error",
                "max_rel_error",
                "n_points",
                "n_samples",
                "n_points_invalid_gt",
            )
        },
    )
    assert result["structure_ok"], result
    assert result["verify_setup"] == "devkit"
    assert result["n_samples"] == 4 and result["n_points"] > 1000
    assert result["median_rel_error"] < 1e-3
    assert result["scene_splits"] == {scene_specs()[0].name: "train", scene_specs()[1].name: "val"}


def test_devkit_chain_is_exact_at_subpixel(nusc):
    """Independent of the pixel rounding: the analytic depth along the ray through the devkit's
    sub-pixel (u, v) must equal the devkit's lidar depth (float32 point storage aside)."""
    k = nf.camera_intrinsic_matrix()
    for sample in nusc.sample:
        cam = nusc.get("sample_data", sample["data"]["CAM_FRONT"])
        points, depth, _ = nusc.explorer.map_pointcloud_to_image(sample["data"]["LIDAR_TOP"], cam["token"])
        t_global_cam = ego_pose(cam["timestamp"]) @ nf.default_T_ego_cam()
        rays = np.stack(
            [(points[0] - k[0, 2]) / k[0, 0], (points[1] - k[1, 2]) / k[1, 1], np.ones(points.shape[1])], -1
        )
        exact = ray_hit(t_global_cam[:3, 3], rays @ t_global_cam[:3, :3].T)
        assert points.shape[1] > 500 and np.max(np.abs(exact - depth) / exact) < 1e-5


def test_check_reports_missing_files(tmp_path, tree):
    broken = tmp_path / "broken"
    shutil.copytree(tree, broken)
    rows = json.loads((broken / nf.DEFAULT_VERSION / "sample_data.json").read_text())
    sweep = next(r for r in rows if not r["is_key_frame"])  # keyframes stay intact, so projection still runs
    (broken / sweep["filename"]).unlink()
    (broken / nf.depth_filename(sweep["token"])).unlink()
    result = devkit_projection_check(broken, max_samples=1)
    assert not result["structure_ok"] and result["n_samples"] == 1
    assert result["missing_files"] == [sweep["filename"]] and result["missing_depth"] == [sweep["token"]]


def test_quaternions_unit_and_nonnegative_w(tree):
    for table in ("calibrated_sensor", "ego_pose"):
        rows = json.loads((tree / nf.DEFAULT_VERSION / f"{table}.json").read_text())
        q = np.array([r["rotation"] for r in rows])
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12) and np.all(q[:, 0] >= 0)
    rows = json.loads((tree / nf.DEFAULT_VERSION / "ego_pose.json").read_text())
    assert all(r["translation"][2] == 0.0 for r in rows)
    cs = {r["token"]: r for r in json.loads((tree / nf.DEFAULT_VERSION / "calibrated_sensor.json").read_text())}
    for row in cs.values():
        ref = nf.default_T_ego_cam() if row["camera_intrinsic"] else nf.default_T_ego_lidar()
        assert np.allclose(quat_wxyz_to_matrix(row["rotation"]), ref[:3, :3], atol=1e-12)


def test_scenes_json_and_depth_files(tree, nusc):
    gt = json.loads((tree / nf.SCENES_JSON).read_text())
    by_name = {s["name"]: s for s in gt["scenes"]}
    a, b = scene_specs()
    assert by_name[a.name]["split"] == "train" and by_name[b.name]["condition"] == "night"
    assert by_name[a.name]["n_camera_frames"] == 7 and by_name[a.name]["metadata"] == {
        "trajectory_id": 0,
        "world_seed": 1,
    }
    for sd in nusc.sample_data:
        if sd["channel"] == "CAM_FRONT":
            d = decode_depth_png(tree / nf.depth_filename(sd["token"]))
            assert d.dtype == np.float32 and d.shape == (900, 1600)
        else:
            pts = np.fromfile(tree / sd["filename"], dtype="<f4")
            assert pts.size % 5 == 0


def test_byte_identical_rerun(tmp_path, tree, frames):
    other = tmp_path / "b"
    write_tree(other, frames, reverse=True)
    files_a = sorted(p.relative_to(tree) for p in tree.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(other) for p in other.rglob("*") if p.is_file())
    assert files_a == files_b
    for rel in files_a:
        assert (tree / rel).read_bytes() == (other / rel).read_bytes(), rel


def test_hdl32e_beams():
    dirs, ring = nf.hdl32e_beam_directions(8)
    assert dirs.shape == (256, 3) and np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    elev = np.rad2deg(np.arcsin(dirs[:32, 2]))
    assert np.allclose(elev[[0, -1]], [-30.67, 10.67]) and np.array_equal(ring[:32], np.arange(32))
    assert np.allclose(dirs[31], [0.0, np.cos(np.deg2rad(10.67)), np.sin(np.deg2rad(10.67))])  # az 0 = forward


def test_condition_rule():
    assert nf.condition_from_description("Night, after rain, many peds") == "night"
    assert nf.condition_from_description("Rain, busy street") == "day-rain"
    assert nf.condition_from_description("after RAIN") == "day-rain"
    assert nf.condition_from_description("Sunny, big street") == "day-clear"


def test_writer_rejects_bad_input(tmp_path, frames):
    spec, cams, lidars = frames[0]
    writer = nf.NuScenesWriter(tmp_path)
    writer.add_scene(spec)
    lifted = cams[0].T_global_ego.copy()
    lifted[2, 3] = 0.5
    with pytest.raises(ValueError, match="z must be 0"):
        writer.write_camera_frame(
            spec.name, nf.CameraFrame(cams[0].timestamp_us, lifted, cams[0].image_rgb, cams[0].depth)
        )
    with pytest.raises(ValueError, match="not in the plan"):
        writer.write_camera_frame(spec.name, nf.CameraFrame(1, cams[0].T_global_ego, cams[0].image_rgb, cams[0].depth))
    small = nf.CameraFrame(cams[0].timestamp_us, cams[0].T_global_ego, cams[0].image_rgb[:450], cams[0].depth)
    with pytest.raises(ValueError, match="image must be"):
        writer.write_camera_frame(spec.name, small)
    with pytest.raises(ValueError, match="frames not written"):
        writer.end_scene(spec.name)
    with pytest.raises(ValueError, match="condition"):
        nf.SceneSpec(**{**spec.__dict__, "description": "Night drive"})
    with pytest.raises(ValueError, match="blacklist"):
        nf.SceneSpec(**{**spec.__dict__, "name": "scene-0161"})
    with pytest.raises(ValueError, match="after the last keyframe"):
        nf.select_camera_keyframes([0, 100, 200], [0, 100])
