"""Differentiable pinhole geometry in torch: depth from disparity, poses from axis-angle, warping.

This is the view synthesis of the paper's Eq. 1 and Eq. 7, ``I_{t'->t} = I_{t'}<proj(D_t, T_{t->t'}, K)>``,
batched and differentiable. Conventions are those of :mod:`pipeline.geometry.camera` (its numpy reference):
pixel ``(u, v)`` with integer values at pixel centres, camera axes x right, y down, z forward, and
``T_a_b`` (4x4) maps points from frame b to frame a, so warping a source into the target uses
``T_source_target``.

Precision: every function computes in at least float32 with autocast switched off (float64 inputs stay
float64), so it gives the same answer in a float32 run and inside a bf16/fp16 autocast region, where
matrix products would otherwise run in half precision. Results come back in that computation dtype.
"""

from __future__ import annotations

import contextlib

import torch
import torch.nn.functional as F

# Rodrigues: the axis is v / (||v|| + eps) so a zero rotation stays finite (Monodepth2 layers.py,
# docs/reference/model.md §1.4).
AXIS_ANGLE_EPS = 1e-7
# Projection: z is clamped to at least this before the perspective division (Monodepth2's Project3D adds
# 1e-7 to z; clamping also keeps points at or behind the camera plane finite; they are flagged invalid).
PROJECTION_EPS = 1e-7
# A warped point counts as "in front" of the source camera above this depth (metres); the numpy reference
# pipeline.geometry.camera.inverse_warp uses the same threshold.
MIN_VALID_Z = 1e-3


def _dtype(*tensors: torch.Tensor) -> torch.dtype:
    """The computation dtype: the inputs' promoted dtype, at least float32."""
    out = torch.float32
    for t in tensors:
        out = torch.promote_types(out, t.dtype)
    return out


def _no_autocast(t: torch.Tensor):
    """Autocast switched off on the tensor's device (a no-op context where autocast does not apply)."""
    try:
        return torch.autocast(device_type=t.device.type, enabled=False)
    except RuntimeError:  # a device type autocast does not know
        return contextlib.nullcontext()


def disp_to_depth(disp: torch.Tensor, min_depth: float, max_depth: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Map the sigmoid output to ``(scaled_disp, depth)``, Monodepth2's ``disp_to_depth``.

    ``scaled_disp = 1/max_depth + (1/min_depth - 1/max_depth) * disp`` lies in ``[1/max_depth, 1/min_depth]``
    and ``depth = 1 / scaled_disp``. ``scaled_disp`` is the inverse depth ``1/D`` of the paper's Eq. 9.
    """
    with _no_autocast(disp):
        disp = disp.to(_dtype(disp))
        min_disp, max_disp = 1.0 / max_depth, 1.0 / min_depth
        scaled = min_disp + (max_disp - min_disp) * disp
        return scaled, 1.0 / scaled


def _eye4(shape: torch.Size, like: torch.Tensor) -> torch.Tensor:
    return torch.eye(4, dtype=like.dtype, device=like.device).repeat(*shape, 1, 1)


def axis_angle_to_matrix(vec: torch.Tensor) -> torch.Tensor:
    """Homogeneous rotation ``(..., 4, 4)`` of axis-angle vectors ``(..., 3)`` (typically ``(B, 3)``).

    Rodrigues' formula, ``R = cos(a) I + sin(a) [k]_x + (1 - cos(a)) k k^T`` with angle ``a = ||v||`` and
    axis ``k = v / (a + eps)``, as in Monodepth2's pose parametrisation. Positive angles turn counter-clockwise
    about the axis (right-hand rule): ``(0, 0, pi/2)`` maps x onto y. Because of the eps the axis is not
    exactly unit, so ``R`` is orthonormal to about ``2 eps / angle`` (as in Monodepth2).
    """
    with _no_autocast(vec):
        vec = vec.to(_dtype(vec))
        angle = torch.linalg.vector_norm(vec, dim=-1, keepdim=True)
        axis = vec / (angle + AXIS_ANGLE_EPS)
        x, y, z = axis.unbind(-1)
        ca, sa = torch.cos(angle[..., 0]), torch.sin(angle[..., 0])
        c = 1.0 - ca
        rows = (
            (ca + x * x * c, x * y * c - z * sa, x * z * c + y * sa),
            (y * x * c + z * sa, ca + y * y * c, y * z * c - x * sa),
            (z * x * c - y * sa, z * y * c + x * sa, ca + z * z * c),
        )
        rot = torch.stack([torch.stack(r, -1) for r in rows], -2)
        out = _eye4(vec.shape[:-1], vec)
        out[..., :3, :3] = rot
        return out


def translation_matrix(t: torch.Tensor) -> torch.Tensor:
    """Homogeneous translation ``(..., 4, 4)`` by vectors ``(..., 3)``."""
    with _no_autocast(t):
        t = t.to(_dtype(t))
        out = _eye4(t.shape[:-1], t)
        out[..., :3, 3] = t
        return out


def transformation_from_parameters(axisangle: torch.Tensor, translation: torch.Tensor, invert: bool) -> torch.Tensor:
    """The 4x4 pose of the pose network's outputs ``(..., 3)`` and ``(..., 3)``.

    ``M = T(t) R(axisangle)``, a rotation then a translation; with ``invert`` the exact inverse
    ``R^T T(-t)`` (Monodepth2's convention: the network predicts one motion and it is inverted for the
    frame that precedes the target).
    """
    rot = axis_angle_to_matrix(axisangle)
    with _no_autocast(rot):
        if invert:
            rot = rot.transpose(-1, -2)
            return rot @ translation_matrix(-translation).to(rot.dtype)
        return translation_matrix(translation).to(rot.dtype) @ rot


def intrinsics_matrix(
    fx: torch.Tensor | float, fy: torch.Tensor | float, cx: torch.Tensor | float, cy: torch.Tensor | float
) -> torch.Tensor:
    """Homogeneous pinhole matrix ``(B, 4, 4)`` from per-sample (``(B,)``) or scalar parameters.

    ``u = fx x / z + cx`` with ``u`` integer at pixel centres. Scalars give ``B = 1``; the dtype is that of
    the tensor arguments (float32 when all are Python numbers).
    """
    tensors = [p for p in (fx, fy, cx, cy) if torch.is_tensor(p)]
    dtype = _dtype(*tensors) if tensors else torch.float32
    device = tensors[0].device if tensors else None
    params = [torch.as_tensor(p, dtype=dtype, device=device).reshape(-1) for p in (fx, fy, cx, cy)]
    fx, fy, cx, cy = torch.broadcast_tensors(*params)
    k = _eye4(fx.shape, fx)
    k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2] = fx, fy, cx, cy
    return k


def scale_intrinsics(k: torch.Tensor, sx: float, sy: float) -> torch.Tensor:
    """Intrinsics ``(..., 3|4, 3|4)`` of the image resized by ``(sx, sy)`` (new size / old size).

    With integer pixel centres a resize maps ``u' = (u + 0.5) sx - 0.5`` (pixel edges, not centres, scale:
    the OpenCV / align_corners=False resize convention, as in
    :func:`pipeline.synthetic.render.scaled_intrinsics`), hence ``fx' = fx sx`` and
    ``cx' = (cx + 0.5) sx - 0.5``, and likewise in y. Implemented as ``S @ K`` so any skew scales too.
    """
    with _no_autocast(k):
        k = k.to(_dtype(k))
        s = torch.eye(k.shape[-1], dtype=k.dtype, device=k.device)
        s[0, 0], s[0, 2] = sx, 0.5 * sx - 0.5
        s[1, 1], s[1, 2] = sy, 0.5 * sy - 0.5
        return s @ k


def pixel_grid(height: int, width: int, dtype: torch.dtype, device: torch.device | None = None) -> torch.Tensor:
    """Homogeneous pixel centres ``(3, H*W)``: rows ``u, v, 1`` in row-major (v, then u) order."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype, device=device), torch.arange(width, dtype=dtype, device=device), indexing="ij"
    )
    return torch.stack([u.reshape(-1), v.reshape(-1), torch.ones_like(u).reshape(-1)], 0)


def backproject(depth: torch.Tensor, inv_k: torch.Tensor) -> torch.Tensor:
    """Homogeneous camera-frame points ``(B, 4, H*W)`` of the z-depth map ``depth`` ``(B, 1, H, W)``.

    ``X = depth * K^-1 (u, v, 1)^T`` for every pixel centre (integer ``u, v``), then a row of ones.
    """
    with _no_autocast(depth):
        dtype = _dtype(depth, inv_k)
        b, _, h, w = depth.shape
        rays = inv_k.to(dtype)[:, :3, :3] @ pixel_grid(h, w, dtype, depth.device)
        points = depth.to(dtype).reshape(b, 1, h * w) * rays
        return torch.cat([points, torch.ones_like(points[:, :1])], 1)


def project(
    points: torch.Tensor, k: torch.Tensor, t: torch.Tensor, height: int, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Project homogeneous points ``(B, 4, H*W)`` through ``K @ T`` into a ``height x width`` image.

    Returns ``(grid (B, H, W, 2), z (B, 1, H, W))``: ``grid`` holds ``(u, v)`` normalised by
    ``2 u / (W - 1) - 1`` (pixel centre 0 -> -1, W-1 -> +1), the ``align_corners=True`` convention of
    ``F.grid_sample``; ``z`` is each point's depth in the camera of ``T``.
    """
    with _no_autocast(points):
        dtype = _dtype(points, k, t)
        cam = (k.to(dtype) @ t.to(dtype))[:, :3, :] @ points.to(dtype)
        z = cam[:, 2:3]
        pix = cam[:, :2] / z.clamp(min=PROJECTION_EPS)
        b = points.shape[0]
        pix = pix.reshape(b, 2, height, width).permute(0, 2, 3, 1)
        scale = torch.tensor([width - 1, height - 1], dtype=dtype, device=points.device)
        grid = 2.0 * pix / scale - 1.0
        return grid, z.reshape(b, 1, height, width)


def warp(
    source: torch.Tensor, depth: torch.Tensor, t_source_target: torch.Tensor, k: torch.Tensor, inv_k: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Synthesise the target view from ``source`` ``(B, C, H, W)`` (Eq. 1; Eq. 7 with the hard-view depth).

    ``depth`` ``(B, 1, H, W)`` is the target's z-depth, ``t_source_target`` maps target-camera points into
    the source camera, ``K``/``inv_K`` ``(B, 4, 4)`` are the (shared) intrinsics at this resolution.
    Returns ``(warped (B, C, H, W), valid (B, 1, H, W) bool)``; valid where the target depth is positive,
    the point lies in front of the source camera (z > ``MIN_VALID_Z``) and inside the source image.

    Sampling is bilinear with ``padding_mode="border"`` and ``align_corners=True``: :func:`project`
    normalises pixel centres with ``W - 1`` (as Monodepth2's Project3D does), and only align_corners=True
    reads that grid back at the same pixel centres. Monodepth2's trainer calls grid_sample without
    align_corners, which since PyTorch 1.3 defaults to False: a half-pixel (scale-dependent) misregistration
    with its own Project3D (docs/reference/model.md §1.4); we pass True, which is PyTorch 0.4.1's behaviour.
    """
    with _no_autocast(source):
        dtype = _dtype(source, depth, t_source_target, k, inv_k)
        b, _, h, w = depth.shape
        grid, z = project(backproject(depth, inv_k), k, t_source_target, h, w)
        warped = F.grid_sample(source.to(dtype), grid, mode="bilinear", padding_mode="border", align_corners=True)
        inside = (grid.abs() <= 1.0).all(-1).unsqueeze(1)
        valid = (depth > 0) & (z > MIN_VALID_Z) & inside
        return warped, valid


def warp_all(
    sources: torch.Tensor, depths: torch.Tensor, t_source_target: torch.Tensor, k: torch.Tensor, inv_k: torch.Tensor
) -> torch.Tensor:
    """Every source warped with every depth map, in one projection and one ``grid_sample`` call.

    ``sources`` ``(N, B, C, H, W)`` with their transforms ``t_source_target`` ``(N, B, 4, 4)``, target depths
    ``depths`` ``(S, B, 1, H, W)`` (e.g. one per decoder scale, all at the image size), intrinsics ``K`` /
    ``inv_K`` ``(B, 4, 4)``. Returns ``(S, N, B, C, H, W)``: entry ``[s, n]`` equals
    ``warp(sources[n], depths[s], t_source_target[n], K, inv_K)[0]`` (the same pixel-centre convention and
    sampling; no validity mask). Each depth map is back-projected once, not once per source.
    """
    with _no_autocast(sources):
        dtype = _dtype(sources, depths, t_source_target, k, inv_k)
        n, s, (b, _, h, w), c = sources.shape[0], depths.shape[0], depths.shape[1:], sources.shape[2]
        points = backproject(depths.reshape(s * b, 1, h, w), inv_k.repeat(s, 1, 1))  # (S*B, 4, HW)
        projection = (k.to(dtype) @ t_source_target.to(dtype))[..., :3, :]  # (N, B, 3, 4)
        cam = projection.unsqueeze(0) @ points.reshape(s, 1, b, 4, h * w)  # (S, N, B, 3, HW)
        pix = cam[..., :2, :] / cam[..., 2:3, :].clamp(min=PROJECTION_EPS)
        pix = pix.reshape(s * n * b, 2, h, w).permute(0, 2, 3, 1)
        scale = torch.tensor([w - 1, h - 1], dtype=dtype, device=sources.device)
        grid = 2.0 * pix / scale - 1.0
        images = sources.to(dtype).unsqueeze(0).expand(s, n, b, c, h, w).reshape(s * n * b, c, h, w)
        warped = F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=True)
        return warped.reshape(s, n, b, c, h, w)


def relative_pose(t_world_target: torch.Tensor, t_world_source: torch.Tensor) -> torch.Tensor:
    """``T_source_target = inv(T_world_source) @ T_world_target`` ``(B, 4, 4)``: target points into the source."""
    with _no_autocast(t_world_target):
        dtype = _dtype(t_world_target, t_world_source)
        return torch.linalg.inv(t_world_source.to(dtype)) @ t_world_target.to(dtype)
