"""Known-answer checks of the differentiable torch geometry (pipeline.geometry.warp)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from pipeline.config import load_params
from pipeline.geometry.camera import inverse_warp
from pipeline.geometry.warp import (
    axis_angle_to_matrix,
    backproject,
    disp_to_depth,
    intrinsics_matrix,
    project,
    relative_pose,
    scale_intrinsics,
    transformation_from_parameters,
    translation_matrix,
    warp,
)
from tests.conftest import PARAMS

H, W = 48, 64
FX, CX, CY = 100.0, 31.5, 23.5


def _k(batch: int = 1) -> torch.Tensor:
    return intrinsics_matrix(torch.full((batch,), FX), torch.full((batch,), FX), CX, CY)


def _random_poses(batch: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return transformation_from_parameters(
        torch.randn(batch, 3, generator=g, dtype=torch.float64),
        torch.randn(batch, 3, generator=g, dtype=torch.float64),
        invert=False,
    )


def test_disp_to_depth_spans_the_depth_range():
    scaled, depth = disp_to_depth(torch.tensor([0.0, 1.0, 0.5]), 0.1, 100.0)
    assert torch.allclose(depth[:2], torch.tensor([100.0, 0.1]))
    assert torch.allclose(scaled * depth, torch.ones(3))
    assert torch.isclose(scaled[2], torch.tensor(0.5 * (0.01 + 10.0)))


def test_axis_angle_known_rotation_and_orthonormality():
    r = axis_angle_to_matrix(torch.tensor([[0.0, 0.0, math.pi / 2]], dtype=torch.float64))
    expected = torch.tensor([[0.0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=torch.float64)
    assert torch.allclose(r[0], expected, atol=1e-12)
    rot = axis_angle_to_matrix(torch.randn(16, 3, generator=torch.Generator().manual_seed(0)))[:, :3, :3]
    assert torch.allclose(rot @ rot.transpose(1, 2), torch.eye(3).expand(16, 3, 3), atol=1e-6)
    assert torch.allclose(torch.linalg.det(rot), torch.ones(16), atol=1e-6)
    # zero rotation stays finite (and exact) thanks to the eps in the axis
    assert torch.equal(axis_angle_to_matrix(torch.zeros(2, 3)), torch.eye(4).expand(2, 4, 4))


def test_transformation_from_parameters_invert_is_the_matrix_inverse():
    g = torch.Generator().manual_seed(1)
    aa = torch.randn(8, 3, generator=g, dtype=torch.float64)
    t = torch.randn(8, 3, generator=g, dtype=torch.float64)
    m = transformation_from_parameters(aa, t, invert=False)
    m_inv = transformation_from_parameters(aa, t, invert=True)
    # exact up to the axis eps: R is orthonormal to ~2 eps / angle (Monodepth2's parametrisation)
    assert torch.allclose(m_inv @ m, torch.eye(4, dtype=torch.float64).expand(8, 4, 4), atol=1e-6)
    assert torch.allclose(m_inv, torch.linalg.inv(m), atol=1e-6)
    # M = T R: the rotation acts first, then the translation
    assert torch.allclose(m, translation_matrix(t) @ axis_angle_to_matrix(aa))
    assert torch.allclose(m[:, :3, 3], t)


def test_backproject_then_project_gives_back_the_pixel_grid():
    k = _k(2)
    depth = torch.rand(2, 1, H, W, generator=torch.Generator().manual_seed(2)) * 40 + 1
    points = backproject(depth, torch.linalg.inv(k))
    grid, z = project(points, k, torch.eye(4).expand(2, 4, 4), H, W)
    assert torch.allclose(z, depth, rtol=1e-5)
    u = (grid[..., 0] + 1) / 2 * (W - 1)
    v = (grid[..., 1] + 1) / 2 * (H - 1)
    assert torch.allclose(u, torch.arange(W, dtype=torch.float32).expand(2, H, W), atol=1e-3)
    assert torch.allclose(v, torch.arange(H, dtype=torch.float32)[:, None].expand(2, H, W), atol=1e-3)
    # the principal point looks straight ahead (integer pixel centres: cx = 31.5 is between pixels 31 and 32)
    assert torch.allclose(points[0, :2].reshape(2, H, W)[:, 23, 31] / depth[0, 0, 23, 31], torch.tensor(-0.005))
    image = torch.rand(2, 3, H, W, generator=torch.Generator().manual_seed(3))
    same = F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=True)
    assert (same - image).abs().max() < 1e-4
    # align_corners=False (Monodepth2's trainer on PyTorch >= 1.3) misreads the same grid by a fraction of a pixel
    off = F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=False)
    assert (off - image).abs().mean() > 1e-2


def test_known_translation_shifts_a_fronto_parallel_plane():
    # A plane at z = 10 seen from a camera 1 m to the right (+x): target pixel u shows source pixel
    # u - fx * 1 / 10 = u - 10.
    k = _k()
    t_world_source = translation_matrix(torch.tensor([[1.0, 0.0, 0.0]]))
    t_source_target = relative_pose(torch.eye(4)[None], t_world_source)
    depth = torch.full((1, 1, H, W), 10.0)
    source = torch.arange(W, dtype=torch.float32).expand(1, 1, H, W)
    warped, valid = warp(source, depth, t_source_target, k, torch.linalg.inv(k))
    u = torch.arange(W, dtype=torch.float32).expand(1, 1, H, W)
    shift = FX * 1.0 / 10.0
    assert valid[..., int(shift) :].all() and not valid[..., : int(shift)].any()
    assert torch.allclose(warped[valid], (u - shift)[valid], atol=1e-4)


def test_scale_intrinsics_follows_the_pixel_centre_convention():
    k = intrinsics_matrix(torch.tensor([120.0]), torch.tensor([110.0]), torch.tensor([63.5]), torch.tensor([47.0]))
    point = torch.tensor([[0.7, -0.4, 5.0, 1.0]]).T[None]  # (1, 4, 1)
    for sx, sy in ((0.5, 0.5), (0.25, 0.375), (2.0, 2.0)):
        ks = scale_intrinsics(k, sx, sy)
        full = (k @ point)[0, :3, 0]
        small = (ks @ point)[0, :3, 0]
        u, v = full[0] / full[2], full[1] / full[2]
        assert torch.isclose(small[0] / small[2], (u + 0.5) * sx - 0.5)
        assert torch.isclose(small[1] / small[2], (v + 0.5) * sy - 0.5)
    # a halved image keeps its centre: cx = (128 - 1) / 2 maps to (64 - 1) / 2
    assert torch.isclose(scale_intrinsics(k, 0.5, 0.5)[0, 0, 2], torch.tensor((128 / 2 - 1) / 2))
    # same convention as the synthetic renderer's numpy helper
    from pipeline.synthetic.render import scaled_intrinsics

    k3 = k[0, :3, :3].double().numpy()
    assert np.allclose(scale_intrinsics(k[:, :3, :3], 0.25, 0.25)[0].numpy(), scaled_intrinsics(k3, 0.25), atol=1e-5)


def test_relative_pose_composes():
    t_world_target, t_world_source = _random_poses(4, 4), _random_poses(4, 5)
    t_source_target = relative_pose(t_world_target, t_world_source)
    assert torch.allclose(t_world_source @ t_source_target, t_world_target, atol=1e-12)
    p_target = torch.tensor([1.0, 2.0, 3.0, 1.0], dtype=torch.float64).expand(4, 4)[..., None]
    # the same world point, reached through the source frame or directly
    assert torch.allclose(t_world_source @ (t_source_target @ p_target), t_world_target @ p_target, atol=1e-12)


def test_warp_is_differentiable_and_float32_under_bf16_autocast():
    k = _k(2)
    depth = torch.full((2, 1, H, W), 8.0, requires_grad=True)
    aa = torch.tensor([[0.0, 0.01, 0.0], [0.0, -0.02, 0.0]], requires_grad=True)
    t = torch.tensor([[0.1, 0.0, 0.5], [0.0, 0.0, -0.5]], requires_grad=True)
    image = torch.rand(2, 3, H, W, generator=torch.Generator().manual_seed(6))
    source = F.avg_pool2d(image, 5, 1, 2)  # smooth, so the gradients of bilinear sampling are informative
    ref, ref_valid = warp(source, depth, transformation_from_parameters(aa, t, False), k, torch.linalg.inv(k))
    (ref - image).abs().mean().backward()
    for grad in (depth.grad, aa.grad, t.grad):
        assert grad is not None and torch.isfinite(grad).all() and grad.abs().sum() > 0
    with torch.autocast("cpu", dtype=torch.bfloat16):
        pose = transformation_from_parameters(aa.to(torch.bfloat16), t.to(torch.bfloat16), False)
        got, got_valid = warp(source, depth.to(torch.bfloat16), pose, k, torch.linalg.inv(k))
    assert got.dtype == torch.float32 and pose.dtype == torch.float32
    # only the bf16 rounding of the inputs differs, not the geometry
    assert (got - ref).abs().mean() < 1e-2 and (got_valid == ref_valid).float().mean() > 0.98


@pytest.fixture(scope="module")
def day_pair():
    """Frames t and t+2 of the synthetic RobotCar day drive, rendered small, with GT depth and poses.

    Rendered at twice the size and box-downsampled (``render_scale=2``) so thin edges do not alias."""
    from pipeline.synthetic.render import render_view, scaled_intrinsics
    from pipeline.synthetic.robotcar_writer import camera_intrinsics, camera_pose, plan_robotcar

    cfg = load_params(PARAMS).synth
    plan = plan_robotcar(cfg, cfg.selected("tiny"), cfg.seed)
    run = next(r for r in plan.runs if r.condition == "day-clear")
    width, height = 256, 192  # RobotCar's 4:3 at 1/5
    k = scaled_intrinsics(camera_intrinsics(), width / 1280)
    i = len(run.frame_us) // 2
    frames = []
    for t_us in (int(run.frame_us[i]), int(run.frame_us[i + 2])):
        tau = float(run.tau(t_us))
        t_world_cam = camera_pose(plan, run, t_us)
        r = render_view(
            plan.world_of(run).scene_at(tau), k, t_world_cam, width, height, "day-clear", 0, render_scale=2.0,
            effects=False
        )
        frames.append((r.rgb, r.depth, t_world_cam))
    return k, frames


def test_warping_a_rendered_frame_with_gt_depth_and_pose_reproduces_the_target(day_pair):
    k, ((img0, depth0, pose0), (img1, _, pose1)) = day_pair
    kt = torch.eye(4)[None].clone()
    kt[0, :3, :3] = torch.from_numpy(k).float()
    target = torch.from_numpy(img0).permute(2, 0, 1)[None]
    source = torch.from_numpy(img1).permute(2, 0, 1)[None]
    t_source_target = relative_pose(torch.from_numpy(pose0)[None], torch.from_numpy(pose1)[None]).float()
    warped, valid = warp(source, torch.from_numpy(depth0)[None, None], t_source_target, kt, torch.linalg.inv(kt))
    assert valid.float().mean() > 0.6
    mask = valid.expand_as(target)
    warped_mae = (warped - target).abs()[mask].mean().item()
    unwarped_mae = (source - target).abs()[mask].mean().item()
    assert warped_mae < 0.02 and unwarped_mae > 2.5 * warped_mae
    # what is left sits on occlusion edges (and moving cars): the typical pixel is reproduced to < 0.5%
    assert (warped - target).abs().mean(1, keepdim=True)[valid].median() < 5e-3
    # the numpy reference warp agrees on the pixels both call valid
    np_warped, np_valid = inverse_warp(img1, depth0, k, k, np.linalg.inv(pose1) @ pose0)
    assert (np_valid == valid[0, 0].numpy()).mean() > 0.99
    both = np_valid & valid[0, 0].numpy()
    assert np.abs(warped[0].permute(1, 2, 0).numpy() - np_warped)[both].mean() < 1e-3
