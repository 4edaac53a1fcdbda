"""Edge-aware smoothness of the mean-normalised inverse depth (paper ``eq:ls``, Eq. 16; Godard et al. 2017)."""

from __future__ import annotations

import torch

from pipeline.losses._precision import upcast

# Added to the per-image mean before dividing (Monodepth2's trainer, docs/reference/model.md §1.4).
MEAN_NORM_EPS = 1e-7


def edge_aware_smoothness(disp: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """``L_smooth = mean |dx d*| exp(-|dx I|) + mean |dy d*| exp(-|dy I|)`` (Eq. 16), a scalar.

    ``disp`` ``(B, 1, h, w)`` is the disparity at scale s and ``image`` ``(B, 3, h, w)`` the colour image at
    the same scale. ``d* = disp / (mean_{H,W} disp + 1e-7)`` per image, so the loss does not reward shrinking
    the disparity; image gradients are averaged over channels. The 1/2^s weighting is the caller's.
    """
    disp, image = upcast(disp, image)
    d = disp / (disp.mean((2, 3), keepdim=True) + MEAN_NORM_EPS)
    dx_d = (d[..., :, :-1] - d[..., :, 1:]).abs()
    dy_d = (d[..., :-1, :] - d[..., 1:, :]).abs()
    dx_i = (image[..., :, :-1] - image[..., :, 1:]).abs().mean(1, keepdim=True)
    dy_i = (image[..., :-1, :] - image[..., 1:, :]).abs().mean(1, keepdim=True)
    return (dx_d * torch.exp(-dx_i)).mean() + (dy_d * torch.exp(-dy_i)).mean()
