"""Known-answer geometry: rotation conventions, quaternions, backprojection and warping."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.geometry.camera import backproject, inverse_warp, project, transform
from pipeline.geometry.transforms import (
    euler_to_matrix,
    matrix_to_euler,
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
    se3_from_xyzrpy,
    se3_inverse,
    xyzrpy_from_se3,
)

K = np.array([[100.0, 0, 63.5], [0, 100.0, 47.5], [0, 0, 1]])


def test_euler_convention_is_rz_ry_rx():
    # yaw of +90 deg maps x onto y; roll applied first: roll 90 then yaw 90 maps y onto z (not x).
    assert np.allclose(euler_to_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(euler_to_matrix(np.pi / 2, 0, np.pi / 2) @ [0, 1, 0], [0, 0, 1])
    rng = np.random.default_rng(0)
    for _ in range(20):
        rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        assert np.allclose(matrix_to_euler(euler_to_matrix(*rpy)), rpy, atol=1e-9)
        t = se3_from_xyzrpy(*rng.normal(size=3), *rpy)
        assert np.allclose(se3_from_xyzrpy(*xyzrpy_from_se3(t)), t)
        assert np.allclose(se3_inverse(t) @ t, np.eye(4))


def test_quaternion_round_trip_and_known_value():
    # 90 deg about z: w = cos 45, z = sin 45.
    q = matrix_to_quat_wxyz(euler_to_matrix(0, 0, np.pi / 2))
    assert np.allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])
    rng = np.random.default_rng(1)
    for _ in range(20):
        r = euler_to_matrix(*rng.uniform(-3, 3, 3))
        q = matrix_to_quat_wxyz(r)
        assert q[0] >= 0 and np.isclose(np.linalg.norm(q), 1)
        assert np.allclose(quat_wxyz_to_matrix(q), r)


def test_project_inverts_backproject():
    depth = np.random.default_rng(2).uniform(1, 50, (96, 128))
    u, v, z = project(backproject(depth, K), K)
    uu, vv = np.meshgrid(np.arange(128), np.arange(96))
    assert np.allclose(u, uu) and np.allclose(v, vv) and np.allclose(z, depth)
    # the principal point looks straight ahead
    assert np.allclose(backproject(np.full((96, 128), 5.0), K)[47, 63, :2], [-0.025, -0.025])


def test_inverse_warp_of_a_fronto_parallel_plane_is_a_shift():
    # A plane at z = 10 seen by a camera moved 1 m to the right (+x): the target pixel u appears at
    # u - fx * 1 / 10 = u - 10 px in the source.
    h, w = 40, 120
    source = np.tile(np.arange(w, dtype=np.float32), (h, 1))[..., None]
    depth = np.full((h, w), 10.0)
    t_world_target = np.eye(4)
    t_world_source = np.eye(4)
    t_world_source[0, 3] = 1.0
    warped, valid = inverse_warp(source, depth, K, K, se3_inverse(t_world_source) @ t_world_target)
    uu = np.tile(np.arange(w, dtype=np.float32), (h, 1))
    assert valid[:, 10:].all() and not valid[:, :10].any()
    assert np.allclose(warped[..., 0][valid], (uu - 10)[valid], atol=1e-3)
    assert np.allclose(transform(np.eye(4), np.ones((2, 3))), 1)


# ---------------------------------------------------------------------------------------------------------
# UTM <-> WGS84 (pipeline.geometry.geodesy)
# ---------------------------------------------------------------------------------------------------------

# (northing, easting) in UTM zone 30N -> (latitude, longitude), computed once with PROJ 9 (pyproj,
# EPSG:32630 -> EPSG:4326); the first row is the synthetic world's origin in Oxford.
_UTM30_REFERENCE = [
    (5735800.0, 620100.0, 51.76019789289783, -1.2597806324539298),
    (5736789.012, 620123.456, 51.769081277900376, -1.2590989786961233),
    (6000000.0, 400000.0, 54.138373317799946, -4.530701256355122),
    (5500000.0, 700000.0, 49.61941719188828, -0.23094225278610908),
    (0.0, 500000.0, 0.0, -3.0),
]


def test_utm_to_wgs84_matches_proj_to_a_millimetre():
    from pipeline.geometry.geodesy import utm_to_wgs84, wgs84_to_utm

    for n, e, lat_ref, lon_ref in _UTM30_REFERENCE:
        lat, lon = utm_to_wgs84(n, e, 30)
        assert abs(lat - lat_ref) * 111_200 < 1e-3  # metres along the meridian
        assert abs(lon - lon_ref) * 111_200 * np.cos(np.deg2rad(lat_ref)) < 1e-3
        n2, e2 = wgs84_to_utm(lat_ref, lon_ref, 30)
        assert abs(n2 - n) < 1e-3 and abs(e2 - e) < 1e-3


def test_utm_round_trip_and_zone_checks():
    from pipeline.geometry.geodesy import utm_to_wgs84, wgs84_to_utm

    n = np.array([5.70e6, 5.75e6, 5.80e6])
    e = np.array([450_000.0, 620_100.0, 700_000.0])
    lat, lon = utm_to_wgs84(n, e, 30)
    assert np.all((lat > 51) & (lat < 53)) and np.all((lon > -4) & (lon < 0))
    n2, e2 = wgs84_to_utm(lat, lon, 30)
    assert np.max(np.abs(n2 - n)) < 1e-3 and np.max(np.abs(e2 - e)) < 1e-3
    with pytest.raises(ValueError, match="zone"):
        utm_to_wgs84(0.0, 500_000.0, 61)
