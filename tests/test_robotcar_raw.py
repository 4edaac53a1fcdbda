"""RobotCar raw-format layer: the writer (pipeline.synthetic.robotcar_format) and the strict reader
(pipeline.data.robotcar.raw) against each other and against the conventions of docs/reference/raw_formats.md Part A."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.data.robotcar import raw
from pipeline.data.robotcar.raw import RobotCarFormatError
from pipeline.geometry import rotations
from pipeline.geometry.geodesy import utm_to_wgs84
from pipeline.geometry.transforms import (
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
    se3_from_xyzrpy,
    se3_inverse,
)
from pipeline.synthetic import robotcar_format as w

# A quarter-resolution stereo_wide_left-like camera keeps the image tests fast.
SMALL_W, SMALL_H = 320, 240
SMALL_F = w.STEREO_WIDE_LEFT_FX / 4
SMALL_CX, SMALL_CY = SMALL_W / 2 - 0.5, SMALL_H / 2 - 0.5
BARREL_K1, BARREL_K2 = -0.2, 0.03


def smooth_rgb(h: int, w_: int, seed: int = 0) -> np.ndarray:
    """A smooth, textured float image in [0.1, 0.9] (wavelengths of 20-60 px, different per channel)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w_].astype(np.float64)
    chans = []
    for _ in range(3):
        acc = np.zeros((h, w_))
        for _ in range(3):
            kx, ky = rng.uniform(-1, 1, 2) * 2 * np.pi / rng.uniform(20, 60)
            acc += np.sin(kx * xx + ky * yy + rng.uniform(0, 2 * np.pi))
        chans.append(0.5 + 0.4 * acc / 3)
    return np.stack(chans, axis=-1)


def random_trajectory(n: int, seed: int = 1) -> np.ndarray:
    """Absolute 4x4 poses of a vehicle driving forward with varying yaw and small roll/pitch."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, 4, 4))
    pose = se3_from_xyzrpy(5.0, -3.0, 0.2, 0.01, -0.02, 2.5)
    for k in range(n):
        out[k] = pose
        step = se3_from_xyzrpy(
            rng.uniform(0.5, 1.0),
            rng.normal(0, 0.02),
            rng.normal(0, 0.01),
            rng.normal(0, 0.005),
            rng.normal(0, 0.005),
            rng.normal(0, 0.05),
        )
        pose = pose @ step
    return out


def rotation_angle(rot: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1)))


# --------------------------------------------------------------------------------------------- Bayer


def test_demosaic_recovers_smooth_image_and_channel_order():
    rgb = np.round(smooth_rgb(96, 128) * 255).astype(np.uint8)
    back = raw.demosaic_gbrg(w.mosaic_gbrg(rgb))
    err = np.abs(back[4:-4, 4:-4].astype(float) - rgb[4:-4, 4:-4]).mean(axis=(0, 1))
    assert np.all(err < 1.0), err  # measured about 0.1-0.3 grey levels per channel
    for channel in range(3):  # pure R, G, B come back as themselves
        pure = np.zeros((16, 16, 3), np.uint8)
        pure[..., channel] = 200
        out = raw.demosaic_gbrg(w.mosaic_gbrg(pure))[4:-4, 4:-4]
        assert np.all(out[..., channel] == 200) and np.all(np.delete(out, channel, axis=-1) == 0)


def test_mosaic_layout_is_gbrg():
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 10, 20, 30  # R, G, B
    assert w.mosaic_gbrg(rgb).tolist() == [[20, 30], [10, 20]]  # row 0: G B, row 1: R G


def test_other_opencv_bayer_codes_are_wrong_for_gbrg():
    """Documents the choice of cv2.COLOR_BayerGR2RGB: the tempting COLOR_BayerGB2RGB swaps R and B."""
    pure_red = np.zeros((16, 16, 3), np.uint8)
    pure_red[..., 0] = 200
    mosaic = w.mosaic_gbrg(pure_red)
    assert raw.GBRG_TO_RGB == cv2.COLOR_BayerGR2RGB
    assert cv2.cvtColor(mosaic, cv2.COLOR_BayerGB2RGB)[8, 8].tolist() == [0, 0, 200]


# --------------------------------------------------------------------------------------- LUT files


def test_lut_write_read_round_trip(tmp_path):
    u, v = w.radial_distortion_lut(SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2)
    path = w.write_distortion_lut(tmp_path / "cam_distortion_lut.bin", u, v)
    assert path.stat().st_size == 2 * SMALL_W * SMALL_H * 8
    values = np.fromfile(path, dtype="<f8")
    assert values[0] == u[0, 0] and values[SMALL_W * SMALL_H] == v[0, 0] and values[1] == u[0, 1]
    map_x, map_y = raw.read_distortion_lut(path, SMALL_W, SMALL_H)
    assert map_x.dtype == np.float32 and map_x.shape == (SMALL_H, SMALL_W)
    np.testing.assert_array_equal(map_x, u.astype(np.float32))
    np.testing.assert_array_equal(map_y, v.astype(np.float32))


def test_lut_wrong_size_raises_naming_file(tmp_path):
    path = tmp_path / "short_distortion_lut.bin"
    np.zeros(2 * 10 * 10 - 1).tofile(path)
    with pytest.raises(RobotCarFormatError) as exc:
        raw.read_distortion_lut(path, 10, 10)
    msg = str(exc.value)
    assert str(path) in msg and "1600 bytes" in msg and "1592 bytes" in msg and "\n" not in msg


def test_official_lut_size():
    """docs/reference/raw_formats.md §A5: a 1280x960 LUT file is 19,660,800 bytes."""
    assert 2 * w.STEREO_WIDTH * w.STEREO_HEIGHT * 8 == 19_660_800


# --------------------------------------------------------------------------------------- undistortion


def identity_maps(h: int, w_: int) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.mgrid[0:h, 0:w_].astype(np.float64)
    return cols, rows


def test_identity_lut_leaves_image_unchanged(tmp_path):
    u, v = identity_maps(40, 60)
    map_x, map_y = raw.read_distortion_lut(w.write_distortion_lut(tmp_path / "id.bin", u, v), 60, 40)
    img = np.random.default_rng(3).integers(0, 256, (40, 60, 3), dtype=np.uint8)
    np.testing.assert_array_equal(raw.undistort(img, map_x, map_y), img)


def test_lut_u_shift_moves_output_one_column(tmp_path):
    u, v = identity_maps(40, 60)
    map_x, map_y = raw.read_distortion_lut(w.write_distortion_lut(tmp_path / "shift.bin", u + 1.0, v), 60, 40)
    img = np.random.default_rng(4).integers(1, 256, (40, 60, 3), dtype=np.uint8)
    out = raw.undistort(img, map_x, map_y)
    np.testing.assert_array_equal(out[:, :-1], img[:, 1:])  # out(row, col) = img(row, col + 1)
    assert np.all(out[:, -1] == 0)  # sampled outside the image -> 0 (docs/reference/raw_formats.md §A5)


def test_inverse_maps_invert_the_forward_model():
    margin = w.required_margin(SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2)
    assert margin > 0  # barrel: the raw corners see beyond the undistorted frame
    maps = w.inverse_distortion_maps(
        SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2, margin
    )
    assert maps.map_x.dtype == np.float32 and maps.canvas_shape == (
        SMALL_H + 2 * margin,
        SMALL_W + 2 * margin,
    )
    # Distort the undistorted positions again with the forward model: must land on the raw pixel.
    x_u = (maps.map_x.astype(np.float64) - margin - SMALL_CX) / SMALL_F
    y_u = (maps.map_y.astype(np.float64) - margin - SMALL_CY) / SMALL_F
    r2 = x_u**2 + y_u**2
    f = 1 + BARREL_K1 * r2 + BARREL_K2 * r2**2
    rows, cols = np.mgrid[0:SMALL_H, 0:SMALL_W]
    assert np.abs(SMALL_F * x_u * f + SMALL_CX - cols).max() < 1e-3  # float32 map rounding only
    assert np.abs(SMALL_F * y_u * f + SMALL_CY - rows).max() < 1e-3
    with pytest.raises(ValueError, match=f"margin >= {margin}"):
        w.inverse_distortion_maps(
            SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2, margin - 1
        )


def test_undistort_of_distorted_canvas_recovers_image():
    margin = w.required_margin(SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2)
    maps = w.inverse_distortion_maps(
        SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2, margin
    )
    canvas = smooth_rgb(*maps.canvas_shape).astype(np.float32)
    distorted = w.distort_canvas(canvas, maps)
    assert distorted.shape == (SMALL_H, SMALL_W, 3) and distorted.dtype == np.float32
    u, v = w.radial_distortion_lut(SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2)
    back = raw.undistort(distorted, u.astype(np.float32), v.astype(np.float32))
    truth = canvas[margin:-margin, margin:-margin]
    inner = (slice(8, -8), slice(8, -8))
    mae = np.abs(back[inner] - truth[inner]).mean()
    assert mae < 2 / 255, mae  # measured 0.12/255 (max 0.75/255)


def test_full_chain_png_to_undistorted_rgb(tmp_path):
    """Render -> distort -> GBRG mosaic -> PNG + LUT file -> load_stereo_image recovers the render."""
    margin = w.required_margin(SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2)
    maps = w.inverse_distortion_maps(
        SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2, margin
    )
    canvas = np.round(smooth_rgb(*maps.canvas_shape, seed=5) * 255).astype(np.uint8)
    png = w.write_stereo_png(tmp_path / "stereo" / "left" / "1000.png", w.mosaic_gbrg(w.distort_canvas(canvas, maps)))
    u, v = w.radial_distortion_lut(SMALL_W, SMALL_H, SMALL_F, SMALL_F, SMALL_CX, SMALL_CY, BARREL_K1, BARREL_K2)
    map_x, map_y = raw.read_distortion_lut(w.write_distortion_lut(tmp_path / "lut.bin", u, v), SMALL_W, SMALL_H)
    stored = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    assert stored.dtype == np.uint8 and stored.ndim == 2
    rgb = raw.load_stereo_image(png, map_x, map_y)
    assert rgb.shape == (SMALL_H, SMALL_W, 3) and rgb.dtype == np.uint8
    inner = (slice(8, -8), slice(8, -8))
    mae = np.abs(rgb[inner].astype(float) - canvas[margin:-margin, margin:-margin][inner]).mean()
    assert mae < 2.0, mae  # grey levels; measured 0.35 (0.33 at 1280x960 with the official intrinsics)


def test_load_stereo_image_rejects_bad_files(tmp_path):
    corrupt = tmp_path / "corrupt.png"
    ok, buf = cv2.imencode(".png", np.zeros((8, 8), np.uint8))
    corrupt.write_bytes(buf.tobytes()[:30])
    with pytest.raises(RobotCarFormatError, match="corrupt.png"):
        raw.load_stereo_image(corrupt, None, None)
    colour = tmp_path / "colour.png"
    cv2.imwrite(str(colour), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(RobotCarFormatError, match="colour.png.*8-bit single-channel"):
        raw.load_stereo_image(colour, None, None)
    with pytest.raises(FileNotFoundError, match="missing.png"):
        raw.load_stereo_image(tmp_path / "missing.png", None, None)


# --------------------------------------------------------------------------------- camera model, text


def test_camera_model_five_lines_and_round_trip(tmp_path):
    path = w.write_camera_model(
        tmp_path,
        w.STEREO_WIDE_LEFT_NAME,
        w.STEREO_WIDE_LEFT_FX,
        w.STEREO_WIDE_LEFT_FY,
        w.STEREO_WIDE_LEFT_CX,
        w.STEREO_WIDE_LEFT_CY,
    )
    text = path.read_text()
    assert len(text.split("\n")) == 5 and not text.endswith("\n") and "  " not in text
    assert text.split("\n")[0] == "983.044006 983.044006 643.646973 493.378998"
    model = raw.read_camera_model(tmp_path)  # default name stereo_wide_left
    assert (model.fx, model.fy, model.cx, model.cy) == (983.044006, 983.044006, 643.646973, 493.378998)
    np.testing.assert_array_equal(model.G_camera_image, w.G_CAMERA_IMAGE_STEREO)
    assert model.lut_path == tmp_path / "stereo_wide_left_distortion_lut.bin"
    # image z (optical axis) is camera x (forward): docs/reference/raw_formats.md §A5
    np.testing.assert_array_equal(model.G_camera_image[:3, :3] @ [0, 0, 1], [1, 0, 0])


def test_camera_model_rejects_blank_line_and_bad_rows(tmp_path):
    path = w.write_camera_model(tmp_path, "cam", 500.0, 500.0, 320.0, 240.0)
    good = path.read_text()
    path.write_text(good + "\n\n")
    with pytest.raises(RobotCarFormatError, match="cam.txt: expected exactly 5 lines, got 6"):
        raw.read_camera_model(tmp_path, "cam")
    path.write_text(good.replace("0.0 1.0 0.0 0.0", "0.0 1.0 0.0", 1))
    with pytest.raises(RobotCarFormatError, match="4 numbers on line"):
        raw.read_camera_model(tmp_path, "cam")


def test_extrinsics_round_trip(tmp_path):
    for name, xyzrpy in [
        ("lms_front", w.EXTRINSICS_LMS_FRONT),
        ("ins", w.EXTRINSICS_INS),
        ("stereo", w.EXTRINSICS_STEREO),
    ]:
        path = w.write_extrinsics(tmp_path / f"{name}.txt", *xyzrpy)
        assert path.read_text().count(" ") == 5
        np.testing.assert_array_equal(raw.read_extrinsics(path), se3_from_xyzrpy(*xyzrpy))
    path = tmp_path / "bad.txt"
    path.write_text("1  0 0 0 0 0\n")  # a double space breaks the SDK's split(' ')
    with pytest.raises(RobotCarFormatError, match="bad.txt.*single spaces"):
        raw.read_extrinsics(path)


def test_timestamps_round_trip_and_malformed_lines(tmp_path):
    t = np.array([1418132416737115, 1418132416799615, 1418132416862115], dtype=np.int64)
    chunks = np.array([1, 1, 2])
    path = w.write_timestamps(tmp_path / "stereo.timestamps", t, chunks)
    assert path.read_text() == "1418132416737115 1\n1418132416799615 1\n1418132416862115 2\n"
    got = raw.read_timestamps(path)
    assert got.dtype == np.int64 and got.shape == (3, 2)
    np.testing.assert_array_equal(got, np.stack([t, chunks], axis=1))
    bad = tmp_path / "bad.timestamps"
    for text, why in [
        ("1 1\n2  1\n", "line 2"),
        ("1 1\n2\t1\n", "line 2"),
        ("1 1\nx 1\n", "line 2"),
        ("2 1\n1 1\n", "ascending"),
        ("1 0\n", "chunk >= 1"),
        ("", "empty"),
        ("1 1\n\n2 1\n", "line 2"),
    ]:
        bad.write_text(text)
        with pytest.raises(RobotCarFormatError, match=why) as exc:
            raw.read_timestamps(bad)
        assert str(bad) in str(exc.value)


# ------------------------------------------------------------------------------------------- poses


def test_se3_stack_matches_scalar_and_batch_quaternions_match_scalar():
    rng = np.random.default_rng(7)
    v = np.column_stack(
        [
            rng.normal(0, 10, (50, 3)),
            rng.uniform(-np.pi, np.pi, (50, 1)),
            rng.uniform(-1.5, 1.5, (50, 1)),
            rng.uniform(-np.pi, np.pi, (50, 1)),
        ]
    )
    stack = raw.se3_stack_from_xyzrpy(v)
    for k in range(50):
        np.testing.assert_allclose(stack[k], se3_from_xyzrpy(*v[k]), atol=1e-14)
        np.testing.assert_allclose(
            rotations.matrices_to_quats_wxyz(stack[k, :3, :3]),
            matrix_to_quat_wxyz(stack[k, :3, :3]),
            atol=1e-12,
        )
    q = rotations.matrices_to_quats_wxyz(stack[:, :3, :3])
    np.testing.assert_allclose(rotations.quats_wxyz_to_matrices(q), stack[:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(rotations.quats_wxyz_to_matrices(q[3]), quat_wxyz_to_matrix(q[3]), atol=1e-15)


def test_vo_write_read_chain_reproduces_poses(tmp_path):
    poses = random_trajectory(60)
    t = 1418132416737115 + 62500 * np.arange(60, dtype=np.int64)  # 16 Hz
    path = w.write_vo(tmp_path / "vo" / "vo.csv", t, poses)
    lines = path.read_text().splitlines()
    assert lines[0] == "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw" and len(lines) == 60
    assert lines[1].startswith(f"{t[1]},{t[0]},")  # source = newer frame
    vo = raw.read_vo(path)
    assert np.all(vo.relative[:, 0, 3] > 0)  # forward driving gives positive x (docs/reference/raw_formats.md §A8)
    chained = raw.chain_vo(vo, require_contiguous=True)
    np.testing.assert_array_equal(chained.timestamps, t)
    expected = se3_inverse(poses[0]) @ poses
    assert np.abs(chained.poses - expected).max() < 1e-9


def test_ins_write_read_reproduces_poses(tmp_path):
    poses = random_trajectory(40, seed=2)
    poses[:, :2, 3] += (5_735_800.0, 620_100.0)  # UTM 30U northing/easting in Oxford
    t = 1418132416737115 + 20000 * np.arange(40, dtype=np.int64)  # 50 Hz
    vel = np.random.default_rng(9).normal(0, 5, (40, 3))
    path = w.write_ins(tmp_path / "gps" / "ins.csv", t, poses, vel)
    header = path.read_text().splitlines()[0].split(",")
    assert (
        len(header) == 15 and header[5:8] == ["northing", "easting", "down"] and header[-3:] == ["roll", "pitch", "yaw"]
    )
    ins = raw.read_ins(path)
    np.testing.assert_array_equal(ins.timestamps, t)
    assert np.abs(ins.poses - poses).max() < 1e-12
    np.testing.assert_array_equal(ins.velocities_ned, vel)
    assert set(ins.status) == {"INS_SOLUTION_GOOD"} and set(ins.utm_zone) == {"30U"}
    lat, lon, alt = ins.latitude_longitude_altitude.T
    assert np.all(np.abs(lat - 51.76) < 0.01) and np.all(np.abs(lon + 1.26) < 0.01)  # Oxford
    lat_ref, lon_ref = utm_to_wgs84(poses[:, 0, 3], poses[:, 1, 3], 30)  # WGS84 of northing/easting
    assert np.abs(lat - lat_ref).max() < 1e-9 and np.abs(lon - lon_ref).max() < 1e-9
    np.testing.assert_allclose(alt, -poses[:, 2, 3], atol=1e-9)


def test_pose_csv_readers_reject_malformed_rows(tmp_path):
    path = tmp_path / "vo.csv"
    header = ",".join(raw.VO_HEADER)
    for body, why in [
        ("2,1,0,0,0,0,0\n", "8 comma-separated fields on line 2, got 7"),
        ("2,1,0,0,0,0,0,0,9\n", "got 9"),
        ("2,1,a,0,0,0,0,0\n", "column 'x' on line 2"),
        ("3,2,0,0,0,0,0,0\n2,1,0,0,0,0,0,0\n", "ascending"),
        ("", "only the header"),
    ]:
        path.write_text(header + "\n" + body)
        with pytest.raises(RobotCarFormatError, match=why):
            raw.read_vo(path)
    path.write_text("timestamp,x\n1,2\n")
    with pytest.raises(RobotCarFormatError, match="vo.csv: expected header"):
        raw.read_vo(path)


def test_write_output_is_byte_identical(tmp_path):
    poses = random_trajectory(10)
    t = 1000 + 62500 * np.arange(10, dtype=np.int64)
    mosaic = w.mosaic_gbrg(np.round(smooth_rgb(48, 64) * 255).astype(np.uint8))
    for run in ("a", "b"):
        w.write_vo(tmp_path / run / "vo.csv", t, poses)
        w.write_ins(tmp_path / run / "ins.csv", t, poses, np.zeros((10, 3)))
        w.write_stereo_png(tmp_path / run / "img.png", mosaic)
        w.write_lms_scan(tmp_path / run / "scan.bin", np.arange(30.0).reshape(10, 3))
    for name in ("vo.csv", "ins.csv", "img.png", "scan.bin"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


# ------------------------------------------------------------------------------------ interpolation


def test_interpolate_poses_knots_halfway_and_bracket():
    p0 = se3_from_xyzrpy(1.0, 2.0, 3.0, 0.1, -0.2, 0.3)
    p1 = p0 @ se3_from_xyzrpy(2.0, 0.5, -0.1, 0.05, 0.1, 0.6)
    p2 = p1 @ se3_from_xyzrpy(1.0, 0.0, 0.0, 0.0, 0.0, -0.4)
    times = np.array([1_000_000, 1_100_000, 1_300_000], dtype=np.int64)
    poses = np.stack([p0, p1, p2])
    np.testing.assert_array_equal(raw.interpolate_poses(times, poses, times), poses)  # exact at knots
    half = raw.interpolate_poses(times, poses, [1_050_000])[0]
    np.testing.assert_allclose(half[:3, 3], (p0[:3, 3] + p1[:3, 3]) / 2, atol=1e-12)
    full_angle = rotation_angle(p0[:3, :3].T @ p1[:3, :3])
    assert abs(rotation_angle(p0[:3, :3].T @ half[:3, :3]) - full_angle / 2) < 1e-12
    assert abs(rotation_angle(half[:3, :3].T @ p1[:3, :3]) - full_angle / 2) < 1e-12
    # Not the SDK's zero-order hold (docs/reference/raw_formats.md §A9 defect 1): a quarter of the way is a quarter.
    quarter = raw.interpolate_poses(times, poses, [1_150_000])[0]
    np.testing.assert_allclose(quarter[:3, 3], 0.75 * p1[:3, 3] + 0.25 * p2[:3, 3], atol=1e-12)
    for outside in (999_999, 1_300_001):  # defect 3: no wrapping or holding outside the bracket
        with pytest.raises(ValueError, match="within the pose bracket"):
            raw.interpolate_poses(times, poses, [1_100_000, outside])


def test_slerp_takes_the_short_arc():
    q0 = matrix_to_quat_wxyz(np.eye(3))
    q1 = -matrix_to_quat_wxyz(se3_from_xyzrpy(0, 0, 0, 0, 0, 0.8)[:3, :3])  # same rotation, other sign
    mid = rotations.quats_wxyz_to_matrices(rotations.slerp(q0, q1, 0.5))
    np.testing.assert_allclose(mid, se3_from_xyzrpy(0, 0, 0, 0, 0, 0.4)[:3, :3], atol=1e-12)


# ------------------------------------------------------------------------------------------- lasers


def test_lms_scan_round_trip_and_truncation(tmp_path):
    dirs = w.lms151_beam_directions()
    assert dirs.shape == (541, 3) and np.allclose(np.linalg.norm(dirs, axis=1), 1) and np.all(dirs[:, 2] == 0)
    span = np.rad2deg(np.arctan2(dirs[-1, 1], dirs[-1, 0]) - np.arctan2(dirs[0, 1], dirs[0, 0]))
    assert np.isclose(span, 270.0) and np.allclose(dirs[270], [1, 0, 0])
    pts = np.column_stack([dirs[:, :2] * 10.0, np.linspace(0, 1, 541)])
    path = w.write_lms_scan(tmp_path / "lms_front" / "1000.bin", pts)
    assert path.stat().st_size == 541 * 24
    np.testing.assert_array_equal(raw.read_lms_scan(path), pts)
    truncated = tmp_path / "1001.bin"
    truncated.write_bytes(path.read_bytes()[:-5])
    with pytest.raises(RobotCarFormatError, match="1001.bin.*multiple of 24 bytes"):
        raw.read_lms_scan(truncated)
