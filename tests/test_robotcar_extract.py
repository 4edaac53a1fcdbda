"""RobotCar extraction (pipeline.data.robotcar.extract and helpers): intrinsics, undistortion, GT, splits,
manifest, bad input, determinism. Uses the session ``tiny_tree`` (read-only) and small hand-built trees."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.config import CropSetting, RobotCarExtractConfig
from pipeline.data import depth_png, manifest
from pipeline.data.errors import DataError
from pipeline.data.robotcar import extract as ex
from pipeline.data.robotcar import groundtruth as gtm
from pipeline.data.robotcar import image_processing as improc
from pipeline.data.robotcar import inputs, raw, splits
from pipeline.data.robotcar import intrinsics as intr
from pipeline.geometry.camera import inverse_warp
from pipeline.geometry.transforms import se3_from_xyzrpy, se3_inverse
from pipeline.synthetic import robotcar_format as rf

DAY = "2014-12-09-13-21-02"
FRAMES_PER_CHUNK = 3  # the tiny profile
TRAIN_CHUNKS = 5
MODEL = intr.model_intrinsics(
    rf.STEREO_WIDE_LEFT_FX, rf.STEREO_WIDE_LEFT_FY, rf.STEREO_WIDE_LEFT_CX, rf.STEREO_WIDE_LEFT_CY
)


# ---------------------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------------------


def _files(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def _without_timing(files: dict[str, bytes]) -> dict[str, bytes]:
    out = dict(files)
    summary = json.loads(out.pop(ex.SUMMARY_FILE))
    # the cached summary holds no run-dependent keys (they go to the stage metrics only)
    assert not [key for key in ex.TIMING_KEYS if key in summary]
    out[ex.SUMMARY_FILE] = json.dumps(summary, sort_keys=True).encode()
    return out


def copy_run(tiny_tree: Path, dst: Path, runs=(DAY,)) -> Path:
    """A writable RobotCar root with the given runs of the tiny tree (without the bulky synthetic_gt)."""
    src = tiny_tree / "robotcar"
    for name in ("models", "extrinsics"):
        shutil.copytree(src / name, dst / name)
    for run in runs:
        shutil.copytree(src / run, dst / run, ignore=shutil.ignore_patterns("synthetic_gt"))
    return dst


def one_run_cfg(**kw) -> RobotCarExtractConfig:
    return RobotCarExtractConfig(runs={DAY: "day-clear"}, **kw)


def frame_times(root: Path, run: str = DAY) -> np.ndarray:
    return raw.read_timestamps(root / run / "stereo.timestamps")


def gaussian_blob(h: int, w: int, x: float, y: float, sigma: float) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    return np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))


def centroid(img: np.ndarray) -> tuple[float, float]:
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]].astype(np.float64)
    return float((img * xx).sum() / img.sum()), float((img * yy).sum() / img.sum())


@pytest.fixture(scope="module")
def extracted(tiny_tree, tiny_robotcar) -> tuple[Path, Path, dict]:
    """The whole tiny tree extracted with the default config (setting M, 2 workers): the session's extraction
    (read-only)."""
    return tiny_tree / "robotcar", tiny_robotcar["frames"], tiny_robotcar["summary"]


# ---------------------------------------------------------------------------------------------------------
# Intrinsics (docs/reference/datasets.md §1.6)
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, fx, fy, cx_table, cy_table",
    [
        ("M", 393.22, 393.22, 257.46, 133.35),
        ("Mstar", 491.52, 491.52, 289.82, 166.69),
        ("paper", 491.52, 468.12, 289.82, 166.37),
    ],
)
def test_intrinsics_of_each_setting(name, fx, fy, cx_table, cy_table):
    setting = RobotCarExtractConfig().settings[name]
    k = intr.processed_intrinsics(MODEL, setting)
    table = intr.corner_convention_intrinsics(MODEL, setting)
    assert (k.width, k.height) == setting.size
    assert k.fx == pytest.approx(fx, abs=0.01) and k.fy == pytest.approx(fy, abs=0.01)
    # The §1.6 table uses cx * s; ours is the pixel-centre convention: (cx + 0.5) s - 0.5.
    assert table.cx == pytest.approx(cx_table, abs=0.01) and table.cy == pytest.approx(cy_table, abs=0.01)
    sx, sy = setting.size[0] / setting.crop[2], setting.size[1] / setting.crop[3]
    assert k.cx == pytest.approx(table.cx + 0.5 * sx - 0.5, abs=1e-9)
    assert k.cy == pytest.approx(table.cy + 0.5 * sy - 0.5, abs=1e-9)


def test_no_adds_fy_bug():
    k = intr.processed_intrinsics(MODEL, RobotCarExtractConfig().settings["M"])
    assert k.fx == pytest.approx(k.fy)  # ADDS code: fy = 262.14 (normalised by 960 instead of 640)
    assert k.fy / k.height == pytest.approx(1.536, abs=1e-3)


def test_intrinsics_follow_cv2_resize():
    """A point at (x, y) in the crop lands where the pixel-centre formula says after cv2.resize INTER_AREA."""
    x0, y0, w, h = 0, 160, 1280, 640
    setting = CropSetting((x0, y0, w, h), (512, 256))
    x, y = 700.3, 250.8  # in the undistorted image
    img = gaussian_blob(960, 1280, x, y, sigma=6.0).astype(np.float32)
    small = cv2.resize(img[y0 : y0 + h, x0 : x0 + w], setting.size, interpolation=cv2.INTER_AREA)
    u, v = centroid(small)
    k = intr.processed_intrinsics(MODEL, setting)
    sx = setting.size[0] / w
    assert u == pytest.approx((x - x0 + 0.5) * sx - 0.5, abs=0.02)
    assert v == pytest.approx((y - y0 + 0.5) * sx - 0.5, abs=0.02)
    # ... i.e. the same shift as the principal point's.
    assert k.cx == pytest.approx((MODEL.cx - x0 + 0.5) * sx - 0.5)


def test_bad_crop_is_a_config_error():
    from pipeline.config import ConfigError

    with pytest.raises(ConfigError, match="inside"):
        intr.processed_intrinsics(MODEL, CropSetting((100, 0, 1280, 640), (512, 256)))
    with pytest.raises(ConfigError, match="unknown setting"):
        ex.select_setting(RobotCarExtractConfig(), "nope")


# ---------------------------------------------------------------------------------------------------------
# Image processing: LUT undistortion on a known distortion (docs/reference/raw_formats.md §A4/A5)
# ---------------------------------------------------------------------------------------------------------

SMALL_W, SMALL_H, SMALL_F = 320, 240, 250.0
SMALL_CX, SMALL_CY = 159.5, 119.5
K1, K2 = -0.25, 0.05


def _distorted_mosaic(canvas_fn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render an undistorted canvas with ``canvas_fn(h, w, margin)``, distort it with the radial model, mosaic.

    Returns (mosaic, lut_u, lut_v)."""
    lens = (SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, K1, K2)
    maps = rf.inverse_distortion_maps(*lens, margin=rf.required_margin(*lens) + 2)
    ch, cw = maps.canvas_shape
    canvas = np.repeat(canvas_fn(ch, cw, maps.margin)[..., None], 3, axis=2)
    distorted = rf.distort_canvas(np.round(canvas * 255).astype(np.uint8), maps)
    u, v = rf.radial_distortion_lut(*lens)
    return rf.mosaic_gbrg(distorted), u.astype(np.float32), v.astype(np.float32)


def test_lut_undistortion_straightens_lines():
    rows = (20.0, 60.0, 200.0)

    def lines(h, w, m):
        yy = np.mgrid[0:h, 0:w][0].astype(np.float64) - m
        return 0.1 + 0.8 * sum(np.exp(-((yy - r) ** 2) / (2 * 1.5**2)) for r in rows)

    mosaic, u, v = _distorted_mosaic(lines)
    full = CropSetting((0, 0, SMALL_W, SMALL_H), (SMALL_W, SMALL_H))
    out = improc.process_mosaic(mosaic, improc.crop_maps(u, v, full)).astype(np.float64)[..., 1] / 255.0 - 0.1
    raw_img = mosaic.astype(np.float64)
    cols = np.arange(10, SMALL_W - 10)
    for r in rows:
        band = slice(int(r) - 8, int(r) + 9)
        yy = np.arange(band.start, band.stop)[:, None]
        fit = (out[band, cols] * yy).sum(0) / out[band, cols].sum(0)
        assert np.abs(fit - r).max() < 0.15, f"row {r}: undistorted line deviates {np.abs(fit - r).max():.3f} px"
    # ... while in the raw (distorted) frame the top line is visibly curved.
    top = raw_img[0:45, cols]
    top = top - top.min(0)
    raw_rows = (top * np.arange(45)[:, None]).sum(0) / top.sum(0)
    assert raw_rows.max() - raw_rows.min() > 3.0


def test_lut_undistortion_maps_a_known_point_back():
    x, y = 40.3, 200.7  # near a corner, where the distortion is strongest

    def dot(h, w, m):
        return 0.9 * gaussian_blob(h, w, x + m, y + m, 2.0)

    mosaic, u, v = _distorted_mosaic(dot)
    full = CropSetting((0, 0, SMALL_W, SMALL_H), (SMALL_W, SMALL_H))
    out = improc.process_mosaic(mosaic, improc.crop_maps(u, v, full)).astype(np.float64)[..., 1]
    cu, cv = centroid(np.where(out > 5, out, 0))
    assert (cu, cv) == pytest.approx((x, y), abs=0.1)
    du, dv = centroid(np.where(mosaic > 5, mosaic.astype(np.float64), 0))
    assert np.hypot(du - x, dv - y) > 3.0  # the raw dot is elsewhere


def test_processing_matches_the_reference_path(tiny_tree):
    """Reference: whole-image float remap (raw.load_stereo_image), crop, INTER_AREA resize. exact=True is
    bit-identical; the default two-stage resampling is too when the scale is an integer (Mstar), and within
    a fraction of a grey level otherwise."""
    root = tiny_tree / "robotcar"
    cam = inputs.load_camera(root)
    t = int(frame_times(root)[4, 0])
    path = root / DAY / "stereo" / "left" / f"{t}.png"
    mosaic = improc.decode_raw_png(path)
    for name, setting in RobotCarExtractConfig().settings.items():
        x0, y0, w, h = setting.crop
        ref = raw.load_stereo_image(path, cam.map_x, cam.map_y)[y0 : y0 + h, x0 : x0 + w]
        ref = cv2.resize(ref, setting.size, interpolation=cv2.INTER_AREA)[..., ::-1]
        exact = improc.process_mosaic(mosaic, improc.crop_maps(cam.map_x, cam.map_y, setting, exact=True))
        assert np.array_equal(exact, ref), name
        fast = improc.process_mosaic(mosaic, improc.crop_maps(cam.map_x, cam.map_y, setting))
        diff = np.abs(fast.astype(np.int16) - ref)
        if name == "Mstar":
            assert diff.max() == 0
        assert diff.mean() < 0.5, (name, diff.mean())


def test_two_stage_resampling_keeps_the_pixel_centre_geometry():
    """A dot at (x, y) of a 2.5x-downscaled crop lands at (x - x0 + 0.5) s - 0.5 on both paths."""
    setting = CropSetting((16, 40, 280, 160), (112, 64))  # 2.5x
    x, y = 150.3, 100.8
    img = np.round(255 * gaussian_blob(SMALL_H, SMALL_W, x, y, 4.0)).astype(np.uint8)
    mosaic = rf.mosaic_gbrg(np.repeat(img[..., None], 3, axis=2))
    cols, rows = np.meshgrid(np.arange(SMALL_W, dtype=np.float32), np.arange(SMALL_H, dtype=np.float32))
    s = setting.size[0] / setting.crop[2]
    for exact in (True, False):
        maps = improc.crop_maps(cols, rows, setting, exact=exact)
        out = improc.process_mosaic(mosaic, maps)[..., 1].astype(np.float64)
        assert centroid(out) == pytest.approx(((x - 16 + 0.5) * s - 0.5, (y - 40 + 0.5) * s - 0.5), abs=0.03)


# ---------------------------------------------------------------------------------------------------------
# Splits (docs/reference/datasets.md §1.2-1.3)
# ---------------------------------------------------------------------------------------------------------


def test_static_frames_break_sequences():
    steps = np.array([0.5, 0.5, 0.5, 0.5, 0.05, 0.5, 0.5, 0.5, 0.5, 0.01, 0.5, 0.5])
    positions = np.concatenate([[0.0], np.cumsum(steps)])[:, None] * np.array([[1.0, 0.0, 0.0]])
    step = splits.step_translations(positions)
    assert step[-1] == pytest.approx(steps[-1])  # the last frame falls back to the previous step
    sel = splits.select_train(np.arange(len(positions)), step, threshold_m=0.1)
    assert sel.static == 2
    targets = [f.index for f in sel.frames if f.role == splits.ROLE_TARGET]
    assert targets == [1, 2, 6, 7, 11]  # runs 0-3, 5-8, 10-12 (static frames 4 and 9 dropped)
    by_index = {f.index: f for f in sel.frames}
    assert (by_index[3].role, by_index[3].prev, by_index[3].next) == (splits.ROLE_NEIGHBOUR, 2, None)
    assert (by_index[5].role, by_index[5].prev, by_index[5].next) == (splits.ROLE_NEIGHBOUR, None, 6)
    assert 4 not in by_index and 9 not in by_index


def test_sequences_shorter_than_three_are_isolated():
    frames, isolated, sequences = splits.sequence_frames(np.array([0, 1, 3, 5, 6, 7]))
    assert isolated == 3 and sequences == 1
    assert [(f.index, f.role, f.prev, f.next) for f in frames] == [
        (5, "neighbour", None, 6),
        (6, "target", 5, 7),
        (7, "neighbour", 6, None),
    ]


def test_test_list_parsers(tmp_path):
    rnw = tmp_path / "test_split.txt"
    rnw.write_text("1418757162925551\n1418757163050507\n\n")
    assert splits.read_rnw_test_list(rnw) == [1418757162925551, 1418757163050507]
    rnw.write_text("1418757162925551 6\n")
    with pytest.raises(DataError, match="line 1"):
        splits.read_rnw_test_list(rnw)
    adds = tmp_path / "val_files.txt"
    adds.write_text("night_val_411/0000029783\nnight_val_411/1210000001\n")
    assert splits.read_adds_test_list(adds) == ["0000029783", "1210000001"]
    mapping = tmp_path / "1216_all_files.txt"
    mapping.write_text("0000029783 1418757162925551\n2014-12-16-18-44-24/stereo/left/1418757163050507.png 1210000001\n")
    assert splits.read_adds_mapping(mapping) == {"0000029783": 1418757162925551, "1210000001": 1418757163050507}
    mapping.write_text("0000029783 0000029784\n")
    with pytest.raises(DataError, match="exactly one"):
        splits.read_adds_mapping(mapping)


# ---------------------------------------------------------------------------------------------------------
# Ground truth on a hand-built scene: a flat wall ahead, constant velocity
# ---------------------------------------------------------------------------------------------------------

WALL_SPEED_MPS = 0.5
WALL_YAW_RATE = 0.02  # rad/s: the car turns (SLERP and the INS lever arm matter)
WALL_INS_HZ = 5.0  # coarse INS: a zero-order hold would be off by up to 0.1 m
WALL_LASER_DISTANCE_M = 8.0  # laser-to-wall distance at the middle test frame
# The real lms_front looks down (pitch -83.5 deg) and never sees a wall ahead in the image, so this scene
# uses a forward-looking laser, pitched up 8 deg: approaching the wall sweeps its scan line down the wall.
WALL_LASER = (2.0, 0.2, 0.0, 0.02, 0.14, 0.03)
T0_US = 1_418_131_300_000_000
FRAME_US = 62_500


def _vehicle(t_us: np.ndarray, t_ref: int) -> np.ndarray:
    """``T_ned_vehicle``: moving north at WALL_SPEED_MPS while yawing at WALL_YAW_RATE; identity at ``t_ref``."""
    dt = (np.asarray(t_us, dtype=np.int64) - t_ref) / 1e6
    return np.stack([se3_from_xyzrpy(WALL_SPEED_MPS * s, 0.0, 0.0, 0.0, 0.0, WALL_YAW_RATE * s) for s in dt])


def _wall_depth(t_world_vehicle: np.ndarray, wall_x: float) -> np.ndarray:
    """Exact z-depth of the plane north = wall_x at every pixel centre of the undistorted image."""
    cols, rows = np.meshgrid(np.arange(1280.0), np.arange(960.0))
    ray = np.stack([(cols - MODEL.cx) / MODEL.fx, (rows - MODEL.cy) / MODEL.fy, np.ones_like(cols)], -1)
    cam = t_world_vehicle @ rf.G_CAMERA_IMAGE_STEREO
    direction = ray @ cam[:3, :3].T
    return (wall_x - cam[0, 3]) / direction[..., 0]


def make_wall_tree(root: Path, ins_margin_s: float = 5.0) -> tuple[np.ndarray, float]:
    """One run (DAY) with 3 chunk-6 frames, INS, VO and lms_front scans of a wall facing the car at north =
    wall_x (the only surface). Returns (frame times, wall_x)."""
    frames = T0_US + 10_000_000 + FRAME_US * np.arange(3)
    t_ref = int(frames[1])
    g_laser = se3_from_xyzrpy(*WALL_LASER)
    g_ins = se3_from_xyzrpy(*rf.EXTRINSICS_INS)
    wall_x = g_laser[0, 3] + WALL_LASER_DISTANCE_M
    run = root / DAY
    rf.write_camera_model(root / "models", "stereo_wide_left", MODEL.fx, MODEL.fy, MODEL.cx, MODEL.cy)
    cols, rows = np.meshgrid(np.arange(1280.0), np.arange(960.0))
    rf.write_distortion_lut(root / "models" / "stereo_wide_left_distortion_lut.bin", cols, rows)  # identity
    for name, values in (("lms_front", WALL_LASER), ("ins", rf.EXTRINSICS_INS), ("stereo", rf.EXTRINSICS_STEREO)):
        rf.write_extrinsics(root / "extrinsics" / f"{name}.txt", *values)
    rf.write_timestamps(run / "stereo.timestamps", frames, np.full(3, 6))
    for t in frames:
        rf.write_stereo_png(run / "stereo" / "left" / f"{t}.png", np.full((960, 1280), 128, np.uint8))
    rf.write_vo(run / "vo" / "vo.csv", frames, _vehicle(frames, t_ref))
    ins_t = np.arange(frames[0] - ins_margin_s * 1e6, frames[-1] + 5e6, 1e6 / WALL_INS_HZ).astype(np.int64) + 37_000
    t_ned_ins = _vehicle(ins_t, t_ref) @ g_ins
    rf.write_ins(run / "gps" / "ins.csv", ins_t, t_ned_ins, np.tile([WALL_SPEED_MPS, 0.0, 0.0], (len(ins_t), 1)))
    scan_t = np.arange(frames[0] - 4.3e6, frames[-1] + 4.3e6, 20_000).astype(np.int64) + 3_000
    rf.write_timestamps(run / "lms_front.timestamps", scan_t, np.full(len(scan_t), 6))
    beams = rf.lms151_beam_directions()
    for t, pose in zip(scan_t, _vehicle(scan_t, t_ref) @ g_laser):
        d = beams @ pose[:3, :3].T
        ok = d[:, 0] > 1e-6
        r = np.where(ok, (wall_x - pose[0, 3]) / np.where(ok, d[:, 0], 1.0), np.inf)
        hit = ok & (r < rf.LMS151_MAX_RANGE_M)
        pts = np.stack([r[hit] * beams[hit, 0], r[hit] * beams[hit, 1], np.ones(hit.sum())], axis=1)
        rf.write_lms_scan(run / "lms_front" / f"{t}.bin", pts)
    return frames, wall_x


def test_gt_of_a_flat_wall_is_the_wall_distance(tmp_path):
    frames, wall_x = make_wall_tree(tmp_path / "rc")
    out = tmp_path / "out"
    cfg = one_run_cfg(gt_pose_source="ins")
    summary = ex.run_extract(cfg, tmp_path / "rc", "M", out, workers=1, progress=False)
    assert summary["counts"]["test"]["day-clear"]["targets"] == 3
    assert summary["counts"]["train"]["day-clear"]["targets"] == 0
    for t in frames:
        depth = depth_png.decode_depth_png(out / "gt" / DAY / f"{t}.png")
        assert depth.shape == (960, 1280)
        expected = _wall_depth(_vehicle(np.array([t]), int(frames[1]))[0], wall_x)
        valid = depth > 0
        assert valid.sum() > 2000
        # 1/256 m quantisation (<= 2 mm) is the only error: a zero-order hold on the 5 Hz INS would be off by
        # up to 10 cm, an off-by-one scan by 1 cm.
        err = np.abs(depth[valid] - expected[valid]).max()
        assert err < 0.0025, (t, err)


def test_gt_needs_poses_bracketing_the_window(tmp_path):
    make_wall_tree(tmp_path / "rc", ins_margin_s=1.0)
    with pytest.raises(DataError, match=r"ins\.csv: expected poses bracketing"):
        ex.run_extract(one_run_cfg(gt_pose_source="ins"), tmp_path / "rc", "M", tmp_path / "out", 1, progress=False)
    assert not (tmp_path / "out").exists()


def test_rasterise_keeps_the_nearest_point():
    k = np.array([[100.0, 0, 10.0], [0, 100.0, 10.0], [0, 0, 1.0]])
    pts = np.array(
        [[0.0, 0.0, 5.0], [0.0, 0.0, 3.0], [0.0, 0.0, 4.0], [0.049, 0.0, 10.0], [0.051, 0.0, 10.0], [0.0, 0.0, 0.05]]
    )
    d = gtm.rasterise_depth(pts, k, 21, 21)
    assert d[10, 10] == 3.0  # nearest of four (u = 10.49 still rounds to pixel 10)
    assert d[10, 11] == 10.0  # u = 10.51 rounds to the next pixel centre
    assert (d > 0).sum() == 2  # the 0.05 m point is closer than GT_MIN_DEPTH_M


def test_depth_png_quantisation():
    depth = np.array([[0.0, 1.0, 2.5, 255.99], [300.0, -1.0, np.nan, 1e-3]])
    q = depth_png.quantise_depth(depth)
    assert q.tolist() == [[0, 256, 640, 65533], [0, 0, 0, 0]]


# ---------------------------------------------------------------------------------------------------------
# The tiny tree, end to end
# ---------------------------------------------------------------------------------------------------------


def test_counts_per_split_and_condition(extracted):
    _, out, summary = extracted
    per_run_train = TRAIN_CHUNKS * FRAMES_PER_CHUNK
    for cond in ("day-clear", "night"):
        assert summary["counts"]["train"][cond] == {"targets": per_run_train - 2, "neighbours": 2}
        assert summary["counts"]["test"][cond] == {"targets": FRAMES_PER_CHUNK, "neighbours": 0}
    df, meta = manifest.read_frames(out / ex.FRAMES_FILE)
    manifest.validate_frames(df)
    assert len(df) == 2 * (per_run_train + FRAMES_PER_CHUNK)
    assert set(df[df.split == "test"]["chunk"]) == {6} and set(df[df.split == "train"]["chunk"]) == {1, 2, 3, 4, 5}
    assert df[df.split == "test"]["gt_depth"].notna().all() and df[df.split == "train"]["gt_depth"].isna().all()
    assert all((out / p).is_file() for p in list(df["image"]) + list(df["gt_depth"].dropna()))
    assert meta["setting"]["name"] == "M" and len(meta["raw_fingerprint"]) == 64
    assert meta["camera_model"]["fx"] == pytest.approx(rf.STEREO_WIDE_LEFT_FX)
    k = intr.processed_intrinsics(MODEL, RobotCarExtractConfig().settings["M"])
    assert np.allclose(df[["fx", "fy", "cx", "cy"]].to_numpy(), [k.fx, k.fy, k.cx, k.cy])
    img = cv2.imread(str(out / df["image"].iloc[0]), cv2.IMREAD_UNCHANGED)
    assert img.shape == (256, 512, 3) and img.dtype == np.uint8
    targets = df[(df.split == "train") & (df.role == "target")]
    assert (targets["translation_prev_m"] > 0.1).all() and (targets["speed_mps"] > 1.0).all()
    summary_file = json.loads((out / ex.SUMMARY_FILE).read_text())
    assert summary_file["counts"] == summary["counts"] and summary["frames_per_second"] > 0
    assert "train: day-clear 13 targets" in ex.format_summary(summary)


def _processed_depth(depth: np.ndarray, crop, size) -> np.ndarray:
    """Sample a 1280x960 depth map at the centres of the processed pixels (nearest)."""
    x0, y0, w, h = crop
    u = (np.arange(size[0]) + 0.5) * w / size[0] - 0.5 + x0
    v = (np.arange(size[1]) + 0.5) * h / size[1] - 0.5 + y0
    uu, vv = np.meshgrid(u.astype(np.float32), v.astype(np.float32))
    return cv2.remap(depth, uu, vv, cv2.INTER_NEAREST)


def _gt_agreement(root: Path, out: Path) -> dict:
    df, _ = manifest.read_frames(out / ex.FRAMES_FILE)
    report = {}
    for cond, rows in df[df.split == "test"].groupby("condition"):
        rel, cov = [], []
        for _, r in rows.iterrows():
            gt = depth_png.decode_depth_png(out / r.gt_depth)
            syn = depth_png.decode_depth_png(root / r.sequence / "synthetic_gt" / "depth" / f"{r.frame_id}.png")
            ok = (gt > 0) & (syn > 0)
            rel.append(np.abs(gt[ok] - syn[ok]) / syn[ok])
            cov.append((gt > 0).mean())
        rel = np.concatenate(rel)
        report[cond] = {"median_rel": float(np.median(rel)), "coverage": float(np.mean(cov))}
    return report


def test_gt_matches_the_synthetic_depth(extracted):
    root, out, summary = extracted
    report = _gt_agreement(root, out)
    assert set(report) == {"day-clear", "night"}
    for r in report.values():
        assert r["median_rel"] < 0.02 and r["coverage"] > 0.01, report
    print("GT vs synthetic:", report)


def test_gt_from_visual_odometry_matches_the_synthetic_depth(tiny_tree, tmp_path):
    """vo.csv covers the whole lms_front span (as real VO does), so the +-4 s window can be built from VO."""
    root = tiny_tree / "robotcar"
    out = tmp_path / "robotcar"
    cfg = RobotCarExtractConfig(gt_pose_source="vo", motion_source="vo")
    summary = ex.run_extract(cfg, root, "M", out, workers=1, progress=False)
    assert summary["counts"]["test"]["night"]["targets"] > 0
    report = _gt_agreement(root, out)
    for r in report.values():
        assert r["median_rel"] < 0.02 and r["coverage"] > 0.01, report


def _warp_mae(root: Path, out: Path, df, crop, cond: str, use_pose: str = "true") -> float:
    ids = df.set_index("frame_id")
    errs = []
    for _, r in df[(df.split == "train") & (df.role == "target") & (df.condition == cond)].iterrows():
        k = np.array([[r.fx, 0, r.cx], [0, r.fy, r.cy], [0, 0, 1.0]])
        tgt = cv2.imread(str(out / r.image))[..., ::-1].astype(np.float32) / 255
        for nid in (r.prev_id, r.next_id):
            n = ids.loc[nid]
            src = cv2.imread(str(out / n.image))[..., ::-1].astype(np.float32) / 255
            d = depth_png.decode_depth_png(root / r.sequence / "synthetic_gt" / "depth" / f"{r.frame_id}.png")
            d = _processed_depth(d, crop, (int(r.width), int(r.height)))
            t_st = se3_inverse(manifest.pose_matrix(n.T_world_cam)) @ manifest.pose_matrix(r.T_world_cam)
            if use_pose == "identity":
                t_st = np.eye(4)
            elif use_pose == "reversed":  # the bug of a relative pose taken the wrong way round
                t_st = se3_inverse(t_st)
            warped, valid = inverse_warp(src, d, k, k, t_st)
            errs.append(np.abs(warped - tgt)[valid].mean())
    return float(np.mean(errs))


def test_warping_consistency_on_processed_images(extracted):
    root, out, _ = extracted
    df, meta = manifest.read_frames(out / ex.FRAMES_FILE)
    crop = meta["setting"]["crop"]
    day, night = _warp_mae(root, out, df, crop, "day-clear"), _warp_mae(root, out, df, crop, "night")
    still = {c: _warp_mae(root, out, df, crop, c, use_pose="identity") for c in ("day-clear", "night")}
    wrong = {c: _warp_mae(root, out, df, crop, c, use_pose="reversed") for c in ("day-clear", "night")}
    print(f"warp MAE on processed images: day {day:.4f} night {night:.4f}; identity {still}; reversed {wrong}")
    assert day < 0.03
    # the poses explain the motion: clearly better than the identity and than the reversed relative pose
    # (the tiny world's steps are 0.3-0.9 m and its night images dark, so night gains less than day)
    for cond, mae in (("day-clear", day), ("night", night)):
        assert mae < 0.85 * still[cond] and mae < 0.85 * wrong[cond], (cond, mae, still, wrong)


def test_rerun_is_byte_identical_and_independent_of_workers(extracted, tiny_tree, tmp_path):
    root, shared, _ = extracted
    first = _without_timing(_files(shared))
    out = tmp_path / "again"
    shutil.copytree(shared, out)  # the session's extraction stays read-only: rerun over a copy of it
    ex.run_extract(RobotCarExtractConfig(), root, "M", out, workers=2, progress=False)  # rerun in place
    assert _without_timing(_files(out)) == first
    one = tmp_path / "one"
    ex.run_extract(RobotCarExtractConfig(), root, "M", one, workers=1, progress=False)
    assert _without_timing(_files(one)) == first


# ---------------------------------------------------------------------------------------------------------
# Bad input: one-line DataError naming the file, nothing written
# ---------------------------------------------------------------------------------------------------------


def _middle_train_png(root: Path) -> Path:
    t = int(frame_times(root)[7, 0])
    return root / DAY / "stereo" / "left" / f"{t}.png"


def _test_window_scan(root: Path) -> Path:
    t = int(frame_times(root)[-1, 0])
    scans = raw.read_timestamps(root / DAY / "lms_front.timestamps")[:, 0]
    s = scans[np.searchsorted(scans, t)]
    return root / DAY / "lms_front" / f"{s}.bin"


def _truncate(path: Path, keep_fraction: float = 0.5, minus: int = 0) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep_fraction) - minus])


CASES = {
    "missing run folder": (lambda r: shutil.rmtree(r / DAY), lambda r: str(r / DAY)),
    "missing stereo.timestamps": (lambda r: (r / DAY / "stereo.timestamps").unlink(), lambda r: "stereo.timestamps"),
    "missing camera model": (
        lambda r: (r / "models" / "stereo_wide_left.txt").unlink(),
        lambda r: "stereo_wide_left.txt",
    ),
    "missing LUT": (
        lambda r: (r / "models" / "stereo_wide_left_distortion_lut.bin").unlink(),
        lambda r: "stereo_wide_left_distortion_lut.bin",
    ),
    "LUT size mismatch": (
        lambda r: _truncate(r / "models" / "stereo_wide_left_distortion_lut.bin", 1.0, 8),
        lambda r: "stereo_wide_left_distortion_lut.bin",
    ),
    "corrupt PNG": (lambda r: _truncate(_middle_train_png(r)), lambda r: _middle_train_png(r).name),
    "truncated scan": (lambda r: _truncate(_test_window_scan(r), 1.0, 5), lambda r: _test_window_scan(r).name),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_raises_a_one_line_data_error(case, tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    damage, named = CASES[case]
    expected = named(root)
    damage(root)
    out = tmp_path / "out"
    with pytest.raises(DataError) as info:
        ex.run_extract(one_run_cfg(), root, "M", out, workers=1, progress=False)
    msg = str(info.value)
    assert expected in msg and "\n" not in msg, msg
    assert not (out / ex.FRAMES_FILE).exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]


def test_corrupt_png_with_workers_leaves_nothing(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    png = _middle_train_png(root)
    _truncate(png)
    with pytest.raises(DataError, match=png.name):
        ex.run_extract(one_run_cfg(), root, "M", tmp_path / "out", workers=2, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rc"]


def test_test_list_timestamp_not_in_run(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    listed = tmp_path / "test_split.txt"
    listed.write_text(f"{int(frame_times(root)[-1, 0])}\n1418131299999999\n")
    cfg = one_run_cfg(test_list={DAY: str(listed)})
    with pytest.raises(DataError, match="1418131299999999") as info:
        ex.run_extract(cfg, root, "M", tmp_path / "out", workers=1, progress=False)
    assert "test_split.txt" in str(info.value)
    assert not (tmp_path / "out").exists()


def test_skip_corrupt_records_the_files(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    png, scan = _middle_train_png(root), _test_window_scan(root)
    _truncate(png)
    _truncate(scan, 1.0, 5)
    out = tmp_path / "out"
    summary = ex.run_extract(one_run_cfg(), root, "M", out, workers=2, skip_corrupt=True, progress=False)
    files = [s["file"] for s in summary["skipped"]]
    assert files == sorted([png.relative_to(root).as_posix(), scan.relative_to(root).as_posix()])
    df, _ = manifest.read_frames(out / ex.FRAMES_FILE)
    assert png.stem not in set(df["frame_id"])
    # frame 7 splits the 15 training frames into runs 0-6 and 8-14: 2 x 5 targets + 4 neighbours
    assert summary["counts"]["train"]["day-clear"] == {"targets": 10, "neighbours": 4}
    assert sorted(p.name for p in (out / "images" / DAY).iterdir()) == sorted(f"{i}.png" for i in df["frame_id"])


def test_absent_chunk_is_skipped_and_counted(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    table = frame_times(root)
    for t in table[table[:, 1] == 3, 0]:
        (root / DAY / "stereo" / "left" / f"{t}.png").unlink()  # chunk 3 not downloaded
    summary = ex.run_extract(one_run_cfg(), root, "M", tmp_path / "out", workers=1, progress=False)
    run = summary["runs"][DAY]
    assert run["png_absent"] == FRAMES_PER_CHUNK and run["train_sequences"] == 2
    assert summary["counts"]["train"]["day-clear"] == {"targets": 4 + 4, "neighbours": 4}


def test_a_chunk_the_run_does_not_have_is_a_clear_error(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    for kw in ({"train_chunks": (1, 9)}, {"test_chunks": (7,)}):
        with pytest.raises(DataError, match=r"stereo.timestamps: expected chunks \[(9|7)\] .* got only chunks "
                                            r"\[1, 2, 3, 4, 5, 6\]"):
            ex.run_extract(one_run_cfg(**kw), root, "M", tmp_path / "out", workers=1, progress=False)
        assert not (tmp_path / "out").exists()


def test_rnw_test_list_and_released_npy_gt(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    table = frame_times(root)
    picked = [int(table[-1, 0]), int(table[4, 0])]  # one test-chunk frame, one from the training chunks
    listed = tmp_path / "test_split.txt"
    listed.write_text("".join(f"{t}\n" for t in picked))
    gt_dir = tmp_path / "released"
    gt_dir.mkdir()
    for t in picked:
        np.save(gt_dir / f"{t}_depth.npy", np.full((960, 1280), 7.25, np.float32))
    cfg = one_run_cfg(test_list={DAY: str(listed)}, released_gt={DAY: str(gt_dir)}, train_chunks=(1, 2))
    out = tmp_path / "out"
    summary = ex.run_extract(cfg, root, "M", out, workers=1, progress=False)
    df, meta = manifest.read_frames(out / ex.FRAMES_FILE)
    test = df[df.split == "test"]
    assert sorted(test["timestamp_us"]) == sorted(picked)
    assert str(picked[1]) not in set(df[df.split == "train"]["frame_id"])  # tested frames never train
    assert summary["counts"]["train"]["day-clear"] == {"targets": 2 + 0, "neighbours": 2}  # runs 0-3 and 5
    for _, r in test.iterrows():
        assert np.all(depth_png.decode_depth_png(out / r.gt_depth) == 7.25)
    assert meta["gt"]["sources"][DAY] == "released"
    assert str(listed) in meta["external_fingerprints"]


def test_adds_test_list_with_mapping_and_png_gt(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    table = frame_times(root)
    t_a, t_b = int(table[-1, 0]), int(table[-2, 0])
    listed = tmp_path / "val_files.txt"
    listed.write_text("day_val_451/0000030525\nday_val_451/0000030526\n")
    mapping = tmp_path / "1209_all_files.txt"
    mapping.write_text(f"0000030525 {DAY}/stereo/left/{t_a}.png\n0000030526 {t_b}\n0000000001 {int(table[0, 0])}\n")
    gt_dir = tmp_path / "day_val_451_gt"
    gt_dir.mkdir()
    for idx in ("0000030525", "0000030526"):
        cv2.imwrite(str(gt_dir / f"{idx}.png"), np.full((960, 1280), 2560, np.uint16))
    cfg = one_run_cfg(
        test_list={DAY: str(listed)},
        test_list_format="adds",
        adds_mapping={DAY: str(mapping)},
        released_gt={DAY: str(gt_dir)},
        released_gt_format="adds_png",
        train_chunks=(1,),
    )
    out = tmp_path / "out"
    ex.run_extract(cfg, root, "M", out, workers=1, progress=False)
    df, _ = manifest.read_frames(out / ex.FRAMES_FILE)
    test = df[df.split == "test"]
    assert sorted(test["timestamp_us"]) == sorted([t_a, t_b])
    assert all(np.all(depth_png.decode_depth_png(out / p) == 10.0) for p in test["gt_depth"])


def test_fingerprint_follows_the_raw_tree(tiny_tree, tmp_path):
    root = copy_run(tiny_tree, tmp_path / "rc")
    cfg = one_run_cfg(train_chunks=(1,))
    ex.run_extract(cfg, root, "M", tmp_path / "a", workers=1, progress=False)
    ex.run_extract(cfg, root, "M", tmp_path / "b", workers=1, progress=False)
    png = _middle_train_png(root)  # not even used by this config: the fingerprint covers the whole tree
    png.write_bytes(png.read_bytes() + b"\0")
    ex.run_extract(cfg, root, "M", tmp_path / "c", workers=1, progress=False)
    fps = [manifest.read_frames(tmp_path / n / ex.FRAMES_FILE)[1]["raw_fingerprint"] for n in "abc"]
    assert fps[0] == fps[1] != fps[2]
