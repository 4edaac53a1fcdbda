"""Self-distillation from the easy branch to the hard branch (paper Eq. 9)."""

from __future__ import annotations

from typing import Literal

import torch

from pipeline.losses._precision import upcast
from pipeline.losses.smoothness import MEAN_NORM_EPS


def self_distillation_loss(
    disp_hard: torch.Tensor,
    disp_easy: torch.Tensor,
    translated: torch.Tensor,
    norm: Literal["mse", "l1"] = "mse",
    mean_normalised: bool = False,
) -> torch.Tensor:
    """``L_sd = || 1/D^h_t - 1/D^e_t ||`` on the samples whose hard image was translated (Eq. 9), a scalar.

    Inputs are inverse depths ``(B, 1, H, W)``: the caller passes the *scaled* disparities of
    :func:`pipeline.geometry.warp.disp_to_depth` (``1/D``, the quantity Eq. 9 is written on), not the raw
    sigmoid outputs (they differ by an affine map, i.e. a constant factor in the loss).

    * ``norm``: Eq. 9's ``||.||_2`` is read as the per-pixel mean squared error (``"mse"``, config
      ``loss.sd_norm``); ``"l1"`` takes the mean absolute difference instead.
    * ``mean_normalised`` (config ``loss.sd_mean_normalised``): each map is first divided by its own
      per-image mean (``d / (mean_{H,W} d + 1e-7)``, the normalisation of the smoothness term). The loss is
      then invariant to a global rescaling of either branch, so it cannot drive the free scale of a
      learned-pose run (Eq. 9 itself grows as 1/D^2 there); with GT poses the scale is fixed and the two
      read alike up to a per-image factor. It does not by itself stop the learned-pose collapse
      (reports/bench_selfsup.md, R8: the finest head saturates far instead of near); see
      :mod:`pipeline.train.teacher` for the cause.
    * The easy branch is only a reference: ``disp_easy`` is detached here (and the trainer computes it
      under ``torch.no_grad``, "the easy branch ... does not require gradient computation").
    * ``translated`` ``(B,)`` bool marks ``h = d->x``; the loss is the mean over those samples only (each
      sample's per-pixel mean, averaged). With no translated sample it is exactly 0, still attached to
      ``disp_hard``'s graph so ``backward`` works.
    """
    if norm not in ("mse", "l1"):
        raise ValueError(f"norm must be 'mse' or 'l1', got {norm!r}")
    hard, easy = upcast(disp_hard, disp_easy.detach())
    translated = torch.as_tensor(translated, dtype=torch.bool, device=hard.device).reshape(-1)
    if not translated.any():
        return hard.sum() * 0
    hard, easy = hard[translated], easy[translated]
    if mean_normalised:
        hard = hard / (hard.mean((2, 3), keepdim=True) + MEAN_NORM_EPS)
        easy = easy / (easy.mean((2, 3), keepdim=True) + MEAN_NORM_EPS)
    diff = hard - easy
    per_pixel = diff * diff if norm == "mse" else diff.abs()
    return per_pixel.flatten(1).mean(1).mean()
