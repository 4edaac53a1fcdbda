"""Errors of predicted relative poses against reference ones (pure functions, torch).

Relative poses are ``T_b_a`` (4x4, points of frame a into frame b). Per pair:

- ``translation_error_m``: ``||t_pred - t_gt||`` (metres, or the model's units when it is scale-free);
- ``translation_error_pct``: the same in % of the true step ``||t_gt||``;
- ``translation_ratio``: ``||t_pred|| / ||t_gt||`` (1 = right magnitude);
- ``translation_cosine``: cosine between ``t_pred`` and ``t_gt`` (1 = right direction);
- ``rotation_error_deg``: the angle of ``R_pred^T R_gt``.

:func:`snippet_ate` is the absolute trajectory error of Monodepth2's ``evaluate_pose.py`` protocol
(Zhou et al.'s SfMLearner): the positions of a short snippet of frames, each trajectory in the coordinates
of the snippet's first frame, the prediction shifted to start at the reference's first position and scaled
by the least-squares factor ``sum(gt * pred) / sum(pred^2)``; the error is ``sqrt(sum(residual^2)) / n``
over the n positions (that protocol's normalisation, not a root-mean-square).

:func:`translation_alignment` is the one least-squares factor ``sum(t_gt . t_pred) / sum(|t_pred|^2)``
over many pairs (a whole test sequence): a scale-free (median-scaled) model's translations in its own
units times this factor are in metres, so the errors of the rescaled poses say whether the *relative*
step lengths and directions are right, as median scaling does for depth.
"""

from __future__ import annotations

import math

import torch

#: pairs with a true step below this (m) are left out of the percentage and ratio (a standing vehicle)
MIN_STEP_M = 1e-3
#: the per-pair errors of :func:`pose_errors` that are reported (``step_m`` is the reference, not an error)
ERROR_KEYS = ("translation_error_m", "translation_error_pct", "translation_ratio", "translation_cosine",
              "rotation_error_deg")


def pose_errors(pred: torch.Tensor, gt: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-pair errors ``(B,)`` of predicted relative poses ``(B, 4, 4)`` against reference ones."""
    pred, gt = pred.double(), gt.double()
    t_pred, t_gt = pred[..., :3, 3], gt[..., :3, 3]
    step = t_gt.norm(dim=-1)
    err = (t_pred - t_gt).norm(dim=-1)
    moving = step > MIN_STEP_M
    safe = torch.where(moving, step, torch.ones_like(step))
    nan = torch.full_like(step, math.nan)
    rel = pred[..., :3, :3].transpose(-1, -2) @ gt[..., :3, :3]
    cos_angle = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1.0, 1.0)
    norm_pred = t_pred.norm(dim=-1)
    cosine = (t_pred * t_gt).sum(-1) / (norm_pred * safe).clamp_min(1e-12)
    return {
        "translation_error_m": err,
        "translation_error_pct": torch.where(moving, 100.0 * err / safe, nan),
        "translation_ratio": torch.where(moving, norm_pred / safe, nan),
        "translation_cosine": torch.where(moving & (norm_pred > 0), cosine, nan),
        "rotation_error_deg": torch.rad2deg(torch.arccos(cos_angle)),
        "step_m": step,
    }


def mean_errors(errors: list[dict[str, torch.Tensor]]) -> dict[str, float | None]:
    """Mean of each :data:`ERROR_KEYS` entry over several :func:`pose_errors` results, NaNs (pairs of a
    standing vehicle) left out; None where nothing is left."""
    out: dict[str, float | None] = {}
    for key in ERROR_KEYS:
        values = torch.cat([e[key] for e in errors])
        values = values[~values.isnan()]
        out[key] = float(values.mean()) if values.numel() else None
    return out


def translation_alignment(pred: torch.Tensor, gt: torch.Tensor) -> float:
    """Least-squares scale (module docstring) of predicted relative poses ``(N, 4, 4)`` onto reference
    ones; 0.0 when every predicted translation is zero."""
    t_pred, t_gt = pred.double()[..., :3, 3], gt.double()[..., :3, 3]
    denom = float((t_pred**2).sum())
    return float((t_pred * t_gt).sum()) / denom if denom > 0 else 0.0


def scale_translation(relative: torch.Tensor, scale: float) -> torch.Tensor:
    """Relative poses ``(N, 4, 4)`` with their translations multiplied by ``scale`` (rotations kept)."""
    out = relative.clone()
    out[..., :3, 3] = out[..., :3, 3] * scale
    return out


def snippet_positions(relative: torch.Tensor) -> torch.Tensor:
    """Camera positions ``(n + 1, 3)`` of a chain of relative poses ``T_{k+1}_k`` ``(n, 4, 4)``, in the
    coordinates of the first frame (which sits at the origin)."""
    pose = torch.eye(4, dtype=torch.float64)
    out = [pose[:3, 3].clone()]
    for t in relative.double():
        pose = pose @ torch.linalg.inv(t)  # T_0_{k+1} = T_0_k @ T_k_{k+1}
        out.append(pose[:3, 3].clone())
    return torch.stack(out)


def snippet_ate(pred_relative: torch.Tensor, gt_relative: torch.Tensor) -> float:
    """Scale-aligned absolute trajectory error of one snippet (module docstring)."""
    gt_xyz = snippet_positions(gt_relative)
    pred_xyz = snippet_positions(pred_relative)
    pred_xyz = pred_xyz + (gt_xyz[0] - pred_xyz[0])
    denom = float((pred_xyz**2).sum())
    scale = float((gt_xyz * pred_xyz).sum()) / denom if denom > 0 else 0.0
    residual = pred_xyz * scale - gt_xyz
    return float(residual.pow(2).sum().sqrt()) / gt_xyz.shape[0]
