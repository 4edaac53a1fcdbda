"""Known-answer geometry: rotation conventions, quaternions, backprojection and warping."""

from __future__ import annotations

import numpy as np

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
