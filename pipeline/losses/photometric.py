"""Photometric error ``pe`` (paper Eq. 3) and the per-pixel minimum reprojection loss (Eq. 2 and Eq. 8).

SSIM follows Wang et al. (2004) on a 3x3 window, computed the way Monodepth2 does (models.md §1.4):
both images reflection-padded by one pixel, local means and (co)variances from a 3x3 average pool.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from pipeline.losses._precision import upcast

# SSIM stabilisers C1 = (K1 L)^2, C2 = (K2 L)^2 with K1 = 0.01, K2 = 0.03 (Wang et al. 2004) and dynamic range
# L = 1 (images in [0, 1]).
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
SSIM_WINDOW = 3  # local window (px), Monodepth2's AvgPool2d(3, 1) after ReflectionPad2d(1)


def _local_mean(x: torch.Tensor) -> torch.Tensor:
    """Mean over the reflection-padded 3x3 window: Monodepth2's ``AvgPool2d(3, 1)(ReflectionPad2d(1)(x))``,
    computed as two 3-tap sums of shifted slices (same values to ~2e-7; 3.6x faster forward and 2.2x faster
    forward + backward on CPU than ``avg_pool2d``, the largest single cost of a training step)."""
    pad = SSIM_WINDOW // 2
    p = F.pad(x, (pad, pad, pad, pad), mode="reflect")
    h, w = x.shape[-2:]
    rows = sum(p[..., i : i + h, :] for i in range(SSIM_WINDOW))
    return sum(rows[..., j : j + w] for j in range(SSIM_WINDOW)) / (SSIM_WINDOW * SSIM_WINDOW)


def ssim_dissimilarity(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """``clamp((1 - SSIM(x, y)) / 2, 0, 1)`` per pixel and channel, ``(B, C, H, W)``.

    The factor 1/2 is the ``alpha / 2`` of Eq. 3: ``pe = alpha * ssim_dissimilarity + (1 - alpha) * L1``.
    """
    x, y = upcast(x, y)
    mu_x, mu_y = _local_mean(x), _local_mean(y)
    sigma_x = _local_mean(x * x) - mu_x * mu_x
    sigma_y = _local_mean(y * y) - mu_y * mu_y
    sigma_xy = _local_mean(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * sigma_xy + SSIM_C2)
    den = (mu_x * mu_x + mu_y * mu_y + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2)
    return torch.clamp((1 - num / den) / 2, 0, 1)


def photometric_error(pred: torch.Tensor, target: torch.Tensor, alpha: float) -> torch.Tensor:
    """``pe(I_a, I_b)`` of Eq. 3 per pixel, ``(B, 1, H, W)``: ``alpha (1 - SSIM)/2 + (1 - alpha) |a - b|``.

    Both terms are averaged over the colour channels; ``alpha`` is ``loss.ssim_alpha`` (0.85).
    """
    pred, target = upcast(pred, target)
    l1 = (pred - target).abs().mean(1, keepdim=True)
    if alpha == 0:
        return l1
    return alpha * ssim_dissimilarity(pred, target).mean(1, keepdim=True) + (1 - alpha) * l1


def errors_against(target: torch.Tensor, images: list[torch.Tensor], alpha: float) -> torch.Tensor:
    """``pe(image_k, target)`` of every image, ``(B, K, H, W)``: one batched call (same values as K calls)."""
    k = len(images)
    errors = photometric_error(torch.cat(images, 0), target.repeat(k, 1, 1, 1), alpha)
    return torch.cat(errors.chunk(k, 0), 1)


def reprojection_loss(
    target: torch.Tensor,
    warped_sources: list[torch.Tensor],
    sources: list[torch.Tensor],
    alpha: float,
    automask: bool,
    min_reprojection: bool,
    identity_noise: float = 1e-5,
    generator: torch.Generator | None = None,
    identity_errors: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
    """Monodepth2's photometric loss ``L_p = min_t' pe(I_t, I_{t'->t})`` (Eq. 2) with auto-masking.

    Generic in what is compared: for PromptMono (Eq. 8) ``target`` is the easy target ``I^e_t`` and
    ``warped_sources`` are the easy sources warped with the hard-view depth, ``I^{e,h}_{t'->t}`` (Eq. 7);
    ``sources`` are the same easy sources unwarped.

    * ``min_reprojection``: per-pixel minimum over the sources' errors (Eq. 2); otherwise their mean.
    * ``automask``: the identity errors ``pe(I_t, I_t')`` of the unwarped sources (each plus Gaussian noise
      of std ``identity_noise``, drawn from ``generator`` when given, to break ties) compete in the same
      per-pixel minimum; where one wins the pixel is static or moves with the camera and contributes its
      identity error, which carries no gradient. Without ``min_reprojection`` the identity errors are averaged
      too, and the averaged identity competes with the averaged reprojection (Monodepth2's avg_reprojection).

    ``identity_errors``: ``errors_against(target, sources, alpha)`` when already computed (it does not depend
    on the depth, so a training step computes it once for all its scales); the noise is still drawn here.

    Returns ``(loss, automask, per_pixel)``: the mean of ``per_pixel`` ``(B, 1, H, W)`` (the selected error),
    and the mask ``(B, 1, H, W)``, True where a reprojection error was selected (None without automask).
    """
    if not warped_sources:
        raise ValueError("reprojection_loss needs at least one warped source")
    if automask and not sources:
        raise ValueError("auto-masking needs the unwarped sources")
    reprojection = errors_against(target, warped_sources, alpha)
    if not min_reprojection:
        reprojection = reprojection.mean(1, keepdim=True)
    if not automask:
        per_pixel = reprojection.min(1, keepdim=True).values
        return per_pixel.mean(), None, per_pixel
    identity = errors_against(target, sources, alpha) if identity_errors is None else identity_errors
    if not min_reprojection:
        identity = identity.mean(1, keepdim=True)
    noise = torch.randn(identity.shape, generator=generator, dtype=identity.dtype, device=identity.device)
    combined = torch.cat([identity + identity_noise * noise, reprojection], 1)
    per_pixel, index = combined.min(1, keepdim=True)
    return per_pixel.mean(), index >= identity.shape[1], per_pixel
