"""`pipeline.data.nuscenes.extract` on the tiny synthetic nuScenes tree, measured against its exact GT.

``synthetic_gt/`` (exact depth per CAM_FRONT image, scene list) is read here only, never by the extractor.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from pipeline.config import NuScenesExtractConfig
from pipeline.data.depth_png import decode_depth_png
from pipeline.data.errors import DataError
from pipeline.data.manifest import pose_matrix, read_frames, validate_frames
from pipeline.data.nuscenes import extract as ex
from pipeline.data.nuscenes.groundtruth import (
    encode_sparse_depth,
    load_sparse_depth,
    rasterise_nearest,
    read_sparse_depth,
)
from pipeline.geometry.camera import inverse_warp
from pipeline.geometry.transforms import se3_inverse

CFG = NuScenesExtractConfig()
VERSION = CFG.version
CAMERA_HZ = 12.0  # synthetic CAM_FRONT rate (NuScenesSynthConfig.camera_hz)
FRAMES_PER_SAMPLE = 6  # 12 Hz camera, 2 Hz keyframes
SPLIT_OF = {"train": "train", "val": "test"}
GT_MEDIAN_REL_MAX = 0.01
WARP_MAE_DAY_CLEAR_MAX = 0.03
WARP_GAIN_MAX = 0.7  # warp error / identity-warp error
# Real CAM_FRONT K (v1.0 calibrated_sensor) and its 576x320 version computed by hand:
# fx' = 1266.417203046554 * 0.36, fy' = 1266.417203046554 * 320 / 900, c' = (c + 0.5) s - 0.5.
K_REAL = ((1266.417203046554, 0.0, 816.2670197447984), (0.0, 1266.417203046554, 491.50706579294757), (0, 0, 1))
K_576 = (455.91019309675943, 450.2816721943303, 293.5361271081274, 174.43584561527024)


# --------------------------------------------------------------------------------------------------
# Helpers (also used to measure the default tree by hand)
# --------------------------------------------------------------------------------------------------


def k_matrix(row) -> np.ndarray:
    return np.array([[row.fx, 0.0, row.cx], [0.0, row.fy, row.cy], [0.0, 0.0, 1.0]])


def read_rgb(path: Path) -> np.ndarray:
    return cv2.imread(str(path), cv2.IMREAD_COLOR)[..., ::-1].astype(np.float32) / 255.0


def exact_depth(raw: Path, token: str) -> np.ndarray:
    return decode_depth_png(raw / "synthetic_gt" / "depth" / f"{token}.png")


def resample_depth(depth: np.ndarray, width: int, height: int) -> np.ndarray:
    """z-depth at the processed pixel centres: processed pixel ``u'`` looks along the ray of full-res
    coordinate ``(u' + 0.5) W / w - 0.5`` (the pixel-centre resize of ``scale_intrinsics``); take the
    full-res pixel whose centre is nearest to it (z of a point does not change with the resize)."""
    big_h, big_w = depth.shape
    cols = np.clip(np.rint((np.arange(width) + 0.5) * big_w / width - 0.5).astype(int), 0, big_w - 1)
    rows = np.clip(np.rint((np.arange(height) + 0.5) * big_h / height - 0.5).astype(int), 0, big_h - 1)
    return depth[np.ix_(rows, cols)]


def gt_relative_errors(out: Path, df: pd.DataFrame, raw: Path) -> tuple[np.ndarray, list[float]]:
    """(|gt - exact| / exact at every sparse GT pixel, per-frame coverage fractions)."""
    errors, coverage = [], []
    for row in df[df["gt_depth"].notna()].itertuples():
        sparse = read_sparse_depth(out / row.gt_depth)
        exact = exact_depth(raw, row.frame_id)[sparse.v.astype(int), sparse.u.astype(int)]
        ok = exact > 0
        errors.append(np.abs(sparse.depth[ok] - exact[ok]) / exact[ok])
        coverage.append(sparse.depth.size / (sparse.width * sparse.height))
    return np.concatenate(errors), coverage


def warp_mae(out: Path, df: pd.DataFrame, raw: Path, use_pose: bool = True) -> dict[str, float]:
    """Mean |target - neighbour warped into the target| on the processed images with the manifest's K and
    T_world_cam and the exact depth, per condition (over every target -> neighbour pair). ``use_pose=False``
    warps with the identity pose: the error of ignoring the motion, for comparison."""
    rows = df.set_index("frame_id")
    per: dict[str, list[float]] = {}
    for t in df[df["role"] == "target"].itertuples():
        target = read_rgb(out / t.image)
        depth = resample_depth(exact_depth(raw, t.frame_id), t.width, t.height)
        for nb_id in (t.prev_id, t.next_id):
            if nb_id is None or pd.isna(nb_id):
                continue
            nb = rows.loc[nb_id]
            t_nb_t = se3_inverse(pose_matrix(nb.T_world_cam)) @ pose_matrix(t.T_world_cam) if use_pose else np.eye(4)
            warped, valid = inverse_warp(read_rgb(out / nb.image), depth, k_matrix(t), k_matrix(nb), t_nb_t)
            per.setdefault(t.condition, []).append(float(np.abs(warped - target)[valid].mean()))
    return {c: float(np.mean(v)) for c, v in per.items()}


def expected_counts(raw: Path) -> dict:
    """Counts per split x condition from synthetic_gt/scenes.json: keyframes every 6th camera frame after
    the lead sweeps, no frames after the last keyframe (the synthetic world's regular plan)."""
    scenes = json.loads((raw / "synthetic_gt" / "scenes.json").read_text())["scenes"]
    counts: dict = {}
    for s in scenes:
        n_cam, n_key = s["n_camera_frames"], s["n_camera_keyframes"]
        lead = n_cam - (n_key - 1) * FRAMES_PER_SAMPLE - 1
        keys = {lead + FRAMES_PER_SAMPLE * j for j in range(n_key)}
        neighbours = {i + d for i in keys for d in (-1, 1) if 0 <= i + d < n_cam} - keys
        both = sum(1 for i in keys if i - 1 >= 0 and i + 1 < n_cam)
        cell = counts.setdefault(SPLIT_OF[s["split"]], {}).setdefault(
            s["condition"], {"targets": 0, "neighbours": 0, "md4all_train": 0}
        )
        cell["targets"] += n_key
        cell["neighbours"] += len(neighbours)
        if s["split"] == "train" and s["condition"] == "day-clear":
            cell["md4all_train"] += both  # the synthetic ego drives at 5-15 m/s: never static
    return counts


def all_files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def without_timing(files: dict[str, bytes]) -> dict[str, bytes]:
    summary = json.loads(files[ex.SUMMARY_FILE])
    # the cached summary holds no run-dependent keys (they go to the stage metrics only)
    assert not [key for key in ex.TIMING_KEYS if key in summary]
    return files | {ex.SUMMARY_FILE: json.dumps(summary, sort_keys=True).encode()}


def copy_tree(src: Path, dst: Path) -> Path:
    """A private copy of the raw tree (without the synthetic GT) to corrupt."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("synthetic_gt"))
    return dst


# --------------------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def raw(tiny_tree) -> Path:
    return tiny_tree / "nuscenes"


@pytest.fixture(scope="module")
def extracted(tiny_nuscenes):
    """The session's extraction of the tiny tree (default config, 2 workers; read-only)."""
    out, summary = tiny_nuscenes["frames"], tiny_nuscenes["summary"]
    df, meta = read_frames(out / ex.MANIFEST_FILE)
    return out, df, meta, summary


# --------------------------------------------------------------------------------------------------
# Pure helpers
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "description, condition",
    [
        ("Night, after rain, many peds, PMD, parking lot, parked bicycles, tight turn", "night"),
        ("Night, big street, bus stop, high speed, construction vehicle", "night"),
        ("Rain, cones, construction site, peds", "day-rain"),
        ("after rain, wet road, parked cars", "day-rain"),
        ("Parking lot, peds, NIGHT lights", "night"),
        ("Wait at intersection, peds, bicycle, big truck", "day-clear"),
    ],
)
def test_condition_rule_on_real_descriptions(description, condition):
    assert ex.condition_from_description(description) == condition


def test_intrinsics_scaling_known_numbers():
    assert ex.scale_intrinsics(K_REAL, (1600, 900), (576, 320)) == pytest.approx(K_576, abs=1e-9)
    # A 4-pixel row resized to 2: the centre 1.5 stays the centre 0.5, pixel centre 0 maps to 0.25 - 0.5.
    assert ex.scale_intrinsics(((1.0, 0, 1.5), (0, 1.0, 0.0), (0, 0, 1)), (4, 2), (2, 1)) == (0.5, 0.5, 0.5, -0.25)


def test_mean_speed_and_md4all_rule():
    assert ex.mean_speed(np.zeros(3), 0, [(np.array([1.0, 0, 0]), 100_000), (np.array([0, 3.0, 0]), -500_000)]) == (
        pytest.approx((10.0 + 6.0) / 2)
    )
    assert ex.mean_speed(np.zeros(3), 0, []) is None

    def frame(token, ts, x, prev=None, next_=None, **kw):
        base = dict(scene="scene-0001", split="train", condition="day-clear", target=False)
        base.update(kw)
        return ex.Frame(
            token,
            base["scene"],
            base["split"],
            base["condition"],
            ts,
            f"{token}.jpg",
            (1600, 900),
            K_REAL,
            np.eye(4),
            (x, 0.0, 0.0),
            prev,
            next_,
            base["target"],
            None,
        )

    # 0.04 m in 83 ms each way = 0.48 m/s: static; 0.05 m = 0.6 m/s: moving.
    for step, expected in ((0.04, False), (0.05, True)):
        frames = {
            "p": frame("p", -83_333, -step, next_="t"),
            "t": frame("t", 0, 0.0, prev="p", next_="n", target=True),
            "n": frame("n", 83_333, step, prev="t"),
        }
        assert ex.is_md4all_train(frames["t"], frames, {"p", "t", "n"}, 0.5) is expected
    assert not ex.is_md4all_train(frames["t"], frames, {"t", "n"}, 0.5)  # a neighbour was dropped
    night = frame("t", 0, 0.0, prev="p", next_="n", target=True, condition="night")
    assert not ex.is_md4all_train(night, frames | {"t": night}, {"p", "t", "n"}, 0.5)


def test_sparse_depth_keeps_the_nearest_point_per_pixel(tmp_path):
    u = np.array([10.4, 9.6, 3.0, 5.49])
    v = np.array([2.0, 2.2, 1.0, 4.51])
    z = np.array([8.0, 5.0, 2.0, 7.0])
    uu, vv, zz = rasterise_nearest(u, v, z, 16, 8)
    assert uu.tolist() == [3, 10, 5] and vv.tolist() == [1, 2, 5] and zz.tolist() == [2.0, 5.0, 7.0]
    path = tmp_path / "gt.npz"
    path.write_bytes(encode_sparse_depth(uu, vv, zz, 16, 8))
    dense = load_sparse_depth(path)
    assert dense.shape == (8, 16) and dense.dtype == np.float32
    assert dense[2, 10] == 5.0 and dense[5, 5] == 7.0 and np.count_nonzero(dense) == 3
    assert encode_sparse_depth(uu, vv, zz, 16, 8) == path.read_bytes()  # deterministic bytes
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(DataError, match=re.escape(str(tmp_path / "bad.npz"))):
        load_sparse_depth(tmp_path / "bad.npz")


# --------------------------------------------------------------------------------------------------
# The extraction on the tiny tree
# --------------------------------------------------------------------------------------------------


def test_counts_per_split_and_condition_match_the_world(extracted, raw):
    out, df, meta, summary = extracted
    expected = expected_counts(raw)
    for split in ("train", "test"):
        for condition in ("day-clear", "night", "day-rain"):
            assert summary["counts"][split][condition] == expected[split][condition], (split, condition)
    assert summary["frames"] == len(df)
    assert meta["md4all_train_size"] == summary["md4all_train"] == int(df["md4all_train"].eq(True).sum())
    assert meta["version"] == VERSION and len(meta["root_fingerprint"]) == 64 and meta["params_used"]["size"]
    assert summary["scenes"]["skipped"] == 0 and summary["skipped"] == []
    assert json.loads((out / ex.SUMMARY_FILE).read_text())["counts"] == summary["counts"]


def test_neighbours_resolve_to_adjacent_sweeps(extracted):
    out, df, _, _ = extracted
    validate_frames(df)
    rows = df.set_index("frame_id")
    targets = df[df["role"] == "target"]
    referenced = set(targets["prev_id"].dropna()) | set(targets["next_id"].dropna())
    assert set(df.loc[df["role"] == "neighbour", "frame_id"]) <= referenced  # no stray neighbour rows
    for t in targets.itertuples():
        for nb_id, sign in ((t.prev_id, -1), (t.next_id, 1)):
            if nb_id is None:
                continue
            nb = rows.loc[nb_id]
            assert (nb.sequence, nb.split, nb.condition) == (t.sequence, t.split, t.condition)
            assert (nb.timestamp_us - t.timestamp_us) * sign == pytest.approx(1e6 / CAMERA_HZ, abs=2)
            centre_gap = np.linalg.norm(pose_matrix(nb.T_world_cam)[:3, 3] - pose_matrix(t.T_world_cam)[:3, 3])
            gap = t.translation_prev_m if sign < 0 else t.translation_next_m
            assert gap == pytest.approx(centre_gap)
        mean_gap = np.nanmean([t.translation_prev_m, t.translation_next_m])
        assert t.speed_mps == pytest.approx(mean_gap * CAMERA_HZ, rel=1e-3)
    assert all((out / p).is_file() for p in df["image"])
    first = cv2.imread(str(out / df["image"].iloc[0]))
    assert first.shape == (320, 576, 3)


def test_md4all_flag_only_on_day_clear_train_targets(extracted):
    _, df, _, _ = extracted
    flagged = df[df["md4all_train"].eq(True)]
    assert len(flagged) > 0
    assert set(flagged["condition"]) == {"day-clear"} and set(flagged["split"]) == {"train"}
    assert set(flagged["role"]) == {"target"}
    assert df.loc[df["role"] == "neighbour", "md4all_train"].isna().all()
    assert df.loc[df["role"] == "target", "md4all_train"].notna().all()
    both = df["prev_id"].notna() & df["next_id"].notna()
    day_train = (df["role"] == "target") & (df["condition"] == "day-clear") & (df["split"] == "train")
    assert flagged.index.tolist() == df.index[day_train & both].tolist()


def test_intrinsics_and_poses_per_frame(extracted):
    _, df, _, _ = extracted
    assert np.allclose(df[["fx", "fy", "cx", "cy"]].to_numpy(), K_576)
    assert (df["width"] == 576).all() and (df["height"] == 320).all()
    for pose in df["T_world_cam"]:
        t = pose_matrix(pose)
        assert np.allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(t[:3, :3]), 1)
        # camera z (forward) is horizontal-ish, camera y points down in the world (z up)
        assert t[2, 1] < -0.9 and abs(t[2, 2]) < 0.1


def test_gt_matches_the_exact_depth(extracted, raw):
    out, df, _, summary = extracted
    gt_rows = df[df["gt_depth"].notna()]
    assert set(gt_rows["role"]) == {"target"} and set(gt_rows["split"]) == {"test"}
    assert len(gt_rows) == int((df["role"].eq("target") & df["split"].eq("test")).sum())
    rel, coverage = gt_relative_errors(out, df, raw)
    assert rel.size > 1000
    assert np.median(rel) < GT_MEDIAN_REL_MAX, np.median(rel)
    assert summary["gt"]["coverage_mean"] == pytest.approx(np.mean(coverage))
    dense = load_sparse_depth(out / gt_rows["gt_depth"].iloc[0])
    assert dense.shape == (900, 1600) and dense[dense > 0].min() > CFG.lidar_min_dist_m


def test_warping_consistency_on_processed_images(extracted, raw):
    out, df, _, _ = extracted
    mae = warp_mae(out, df, raw)
    assert set(mae) == {"day-clear", "night", "day-rain"}
    assert mae["day-clear"] < WARP_MAE_DAY_CLEAR_MAX, mae
    # and the pose explains the motion: far better than warping with the identity (0.6: a wrong-way pose
    # or a mis-scaled K lands above the identity warp on the default tree)
    still = warp_mae(out, df, raw, use_pose=False)
    assert all(mae[c] < WARP_GAIN_MAX * still[c] for c in mae), (mae, still)


def test_rerun_is_byte_identical_and_independent_of_workers(extracted, raw, tmp_path):
    out_a = extracted[0]
    reference = without_timing(all_files(out_a))
    out_b = tmp_path / "b"
    ex.run_extract(CFG, raw, out_b, workers=1, progress=False)
    assert without_timing(all_files(out_b)) == reference
    ex.run_extract(CFG, raw, out_b, workers=1, progress=False)  # rerun over an existing output
    assert without_timing(all_files(out_b)) == reference


# --------------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------------


@pytest.fixture
def bad_tree(raw, tmp_path) -> Path:
    return copy_tree(raw, tmp_path / "raw")


def _keyframe(df: pd.DataFrame, split: str) -> pd.Series:
    return df[(df["role"] == "target") & (df["split"] == split)].iloc[0]


def _raw_sample_data(root: Path) -> dict[str, dict]:
    return {sd["token"]: sd for sd in json.loads((root / VERSION / "sample_data.json").read_text())}


def _lidar_file(root: Path, cam_token: str) -> Path:
    sds = _raw_sample_data(root)
    sample = sds[cam_token]["sample_token"]
    lidar = [sd for sd in sds.values() if sd["sample_token"] == sample and sd["fileformat"] == "pcd"]
    return root / lidar[0]["filename"]


def _replace(path: Path, data: bytes) -> None:
    path.unlink()
    path.write_bytes(data)


def _corrupt(kind: str, root: Path, df: pd.DataFrame) -> Path:
    sds = _raw_sample_data(root)
    if kind == "corrupt_image":
        path = root / sds[_keyframe(df, "train")["frame_id"]]["filename"]
        _replace(path, b"\xff\xd8 this is not a JPEG" * 10)
    elif kind == "missing_image":
        path = root / sds[_keyframe(df, "test")["prev_id"]]["filename"]
        path.unlink()
    elif kind == "truncated_lidar":
        path = _lidar_file(root, _keyframe(df, "test")["frame_id"])
        _replace(path, path.read_bytes()[:-7])
    elif kind in ("nan_lidar", "far_lidar"):
        path = _lidar_file(root, _keyframe(df, "test")["frame_id"])
        points = np.fromfile(path, dtype=np.float32).reshape(-1, 5)
        points[3, 1] = np.nan if kind == "nan_lidar" else 3.0e7  # a flipped exponent bit
        _replace(path, points.tobytes())
    elif kind == "truncated_table":
        path = root / VERSION / "sample_data.json"
        _replace(path, path.read_bytes()[: path.stat().st_size // 2])
    elif kind in ("pose_without_translation", "pose_with_nan", "zero_intrinsics", "keyframes_out_of_order"):
        table = {"pose_without_translation": "ego_pose", "pose_with_nan": "ego_pose", "zero_intrinsics":
                 "calibrated_sensor", "keyframes_out_of_order": "sample_data"}[kind]
        path = root / VERSION / f"{table}.json"
        records = json.loads(path.read_text())
        used = sds[_keyframe(df, "train")["frame_id"]]
        if kind == "keyframes_out_of_order":  # the second keyframe of a scene dated before the first
            samples = json.loads((root / VERSION / "sample.json").read_text())
            cams = {sd["sample_token"]: sd for sd in sds.values() if sd["is_key_frame"] and "CAM_FRONT" in
                    sd["filename"]}
            first = next(s for s in samples if s["next"] and s["prev"] == "")
            earlier = cams[first["token"]]["timestamp"] - 1000
            for r in records:
                if r["token"] == cams[first["next"]]["token"]:
                    r["timestamp"] = earlier
        else:
            token = used["ego_pose_token" if table == "ego_pose" else "calibrated_sensor_token"]
            for r in records:
                if r["token"] == token:
                    if kind == "pose_without_translation":
                        del r["translation"]
                    elif kind == "pose_with_nan":
                        r["rotation"][0] = float("nan")
                    else:
                        r["camera_intrinsic"] = [[0.0] * 3] * 3
        _replace(path, json.dumps(records).encode())
    else:  # pragma: no cover
        raise ValueError(kind)
    return path


@pytest.mark.parametrize("kind", ["corrupt_image", "truncated_lidar", "nan_lidar", "far_lidar",
                                  "truncated_table", "pose_without_translation", "pose_with_nan", "zero_intrinsics",
                                  "keyframes_out_of_order"])
def test_bad_file_raises_naming_it_and_writes_nothing(kind, extracted, bad_tree, tmp_path):
    path = _corrupt(kind, bad_tree, extracted[1])
    out = tmp_path / "out"
    with pytest.raises(DataError, match=re.escape(str(path))) as info:
        ex.run_extract(CFG, bad_tree, out, workers=1, progress=False)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: ") and "expected" in message, message
    assert not (out / ex.MANIFEST_FILE).exists()
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def _delete_blobs(root: Path, df: pd.DataFrame) -> list[Path]:
    """Two CAM_FRONT files (a test keyframe's neighbour sweep, a training keyframe) and a test keyframe's
    LIDAR_TOP sweep: a partial download."""
    sds = _raw_sample_data(root)
    gone = [root / sds[_keyframe(df, "test")["prev_id"]]["filename"],
            root / sds[_keyframe(df, "train")["frame_id"]]["filename"],
            _lidar_file(root, _keyframe(df, "test")["frame_id"])]
    for path in gone:
        path.unlink()
    return gone


def test_missing_blobs_are_listed_before_any_frame_work(extracted, bad_tree, tmp_path, monkeypatch):
    gone = _delete_blobs(bad_tree, extracted[1])

    def no_frame_work(task):
        raise AssertionError("a frame was processed before the missing files were reported")

    monkeypatch.setattr(ex, "process_frame", no_frame_work)
    with pytest.raises(DataError) as info:
        ex.run_extract(CFG, bad_tree, tmp_path / "out", workers=1, progress=False)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{bad_tree}: expected the files the tables list"), message
    groups = {"/".join(p.relative_to(bad_tree).parts[:2]) for p in gone}
    assert len(groups) >= 2
    for path in gone:
        assert path.name in message
    for group in groups:
        n = sum("/".join(p.relative_to(bad_tree).parts[:2]) == group for p in gone)
        assert f"{group} {n} (first: " in message, (group, message)
    # the test keyframe lost its LiDAR and its neighbour's image: counted once, as one frame each
    assert f"got {len(gone)} frames with a missing file" in message, message
    assert "--skip-corrupt" in message and "extract.nuscenes.skip_corrupt=true" in message
    assert not (tmp_path / "out").exists()


def test_skip_corrupt_drops_frames_with_missing_blobs(extracted, bad_tree, tmp_path):
    gone = _delete_blobs(bad_tree, extracted[1])
    summary = ex.run_extract(CFG, bad_tree, tmp_path / "out", workers=2, progress=False, skip_corrupt=True)
    skipped = {s["file"]: s["error"] for s in summary["skipped"]}
    assert set(skipped) == {str(p) for p in gone}
    assert all(e.endswith("got no such file") for e in skipped.values()), skipped
    got, _ = read_frames(tmp_path / "out" / ex.MANIFEST_FILE)
    assert _keyframe(extracted[1], "train")["frame_id"] not in set(got["frame_id"])
    assert len(got) < len(extracted[1])


def test_missing_map_masks_are_one_line(bad_tree, tmp_path):
    masks = sorted((bad_tree / "maps").glob("*.png"))
    assert masks
    masks[0].unlink()
    with pytest.raises(DataError, match=re.escape(str(masks[0])) + r": expected the map masks of map.json "
                                        r"\(1 of \d+ missing") as info:
        ex.run_extract(CFG, bad_tree, tmp_path / "out", workers=1, progress=False)
    assert "\n" not in str(info.value) and not (tmp_path / "out").exists()


def test_unknown_version_lists_the_version_folders(raw, tmp_path):
    cfg = NuScenesExtractConfig(version="v1.0-mini")
    with pytest.raises(DataError, match=re.escape(str(raw / "v1.0-mini"))) as info:
        ex.run_extract(cfg, raw, tmp_path / "out", workers=1, progress=False)
    assert VERSION in str(info.value) and "\n" not in str(info.value)
    assert not (tmp_path / "out").exists()


def test_skip_corrupt_records_and_drops_the_frame(extracted, bad_tree, tmp_path):
    _, df, _, _ = extracted
    md4all_target = df[df["md4all_train"].eq(True)].iloc[0]
    sds = _raw_sample_data(bad_tree)
    broken_nb = bad_tree / sds[md4all_target["next_id"]]["filename"]
    _replace(broken_nb, b"garbage")
    test_target = _keyframe(df, "test")
    lidar = _corrupt("truncated_lidar", bad_tree, df)
    out = tmp_path / "out"
    summary = ex.run_extract(CFG, bad_tree, out, workers=1, progress=False, skip_corrupt=True)
    assert sorted(s["file"] for s in summary["skipped"]) == sorted([str(broken_nb), str(lidar)])
    assert {s["frame_id"] for s in summary["skipped"]} == {md4all_target["next_id"], test_target["frame_id"]}
    got, _ = read_frames(out / ex.MANIFEST_FILE)
    rows = got.set_index("frame_id")
    assert md4all_target["next_id"] not in rows.index and test_target["frame_id"] not in rows.index
    assert rows.loc[md4all_target["frame_id"], "next_id"] is None
    assert not rows.loc[md4all_target["frame_id"], "md4all_train"]
    assert summary["md4all_train"] == extracted[3]["md4all_train"] - 1
    # the dropped test target's own neighbours went with it (no other target references them)
    for nb in (test_target["prev_id"], test_target["next_id"]):
        if nb is not None:
            assert nb not in rows.index
    on_disk = {p.relative_to(out).as_posix() for p in (out / ex.IMAGE_DIR).rglob("*.jpg")}
    assert on_disk == set(got["image"])
    assert {p.relative_to(out).as_posix() for p in (out / ex.GT_DIR).rglob("*.npz")} == set(got["gt_depth"].dropna())
