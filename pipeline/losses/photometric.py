"""Photometric error ``pe`` (paper Eq. 3) and the per-pixel minimum reprojection loss (Eq. 2 and Eq. 8).

SSIM follows Wang et al. (2004) on a 3x3 window, computed the way Monodepth2 does (:mod:`pipeline.losses.ssim`).
"""

from __future__ import annotations

import torch

from pipeline.losses._precision import upcast
from pipeline.losses.ssim import LocalStatistics, local_statistics, ssim_dissimilarity_to


def ssim_dissimilarity(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """``clamp((1 - SSIM(x, y)) / 2, 0, 1)`` per pixel and channel, ``(B, C, H, W)`` (:mod:`pipeline.losses.ssim`).

    The factor 1/2 is the ``alpha / 2`` of Eq. 3: ``pe = alpha * ssim_dissimilarity + (1 - alpha) * L1``.
    """
    x, y = upcast(x, y)
    return ssim_dissimilarity_to(x, local_statistics(y))


def photometric_errors(
    images: torch.Tensor, target: torch.Tensor, alpha: float, reference: LocalStatistics | None = None
) -> torch.Tensor:
    """``pe(image, target)`` of Eq. 3 per pixel for a stack ``images`` ``(..., C, H, W)`` against one ``target``
    ``(B, C, H, W)`` broadcast over the leading dimensions: ``(..., 1, H, W)``. ``reference``: the target's
    :func:`local_statistics` when already computed. Same values as :func:`photometric_error` image by image."""
    images, target = upcast(images, target)
    l1 = (images - target).abs().mean(-3, keepdim=True)
    if alpha == 0:
        return l1
    reference = local_statistics(target) if reference is None else reference  # target already upcast
    return alpha * ssim_dissimilarity_to(images, reference).mean(-3, keepdim=True) + (1 - alpha) * l1


def photometric_error(pred: torch.Tensor, target: torch.Tensor, alpha: float) -> torch.Tensor:
    """``pe(I_a, I_b)`` of Eq. 3 per pixel, ``(B, 1, H, W)``: ``alpha (1 - SSIM)/2 + (1 - alpha) |a - b|``.

    Both terms are averaged over the colour channels; ``alpha`` is ``loss.ssim_alpha`` (0.85).
    """
    return photometric_errors(pred, target, alpha)


def errors_against(
    target: torch.Tensor, images: list[torch.Tensor], alpha: float, reference: LocalStatistics | None = None
) -> torch.Tensor:
    """``pe(image_k, target)`` of every image, ``(B, K, H, W)``: one batched call (same values as K calls)."""
    return photometric_errors(torch.stack(images), target, alpha, reference)[:, :, 0].transpose(0, 1)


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
    identity = None
    if automask:
        identity = errors_against(target, sources, alpha) if identity_errors is None else identity_errors
    return select_reprojection(reprojection, identity, min_reprojection, identity_noise, generator)


def select_reprojection(
    reprojection: torch.Tensor,
    identity: torch.Tensor | None,
    min_reprojection: bool,
    identity_noise: float = 1e-5,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
    """The per-pixel selection of :func:`reprojection_loss` from its errors: ``reprojection`` ``(B, K, H, W)``
    of the warped sources and ``identity`` ``(B, K, H, W)`` of the unwarped ones (None: no auto-masking).
    Draws the identity noise (one float32 ``randn`` of the identity errors' shape) from ``generator``."""
    if not min_reprojection:
        reprojection = reprojection.mean(1, keepdim=True)
    if identity is None:
        per_pixel = reprojection.min(1, keepdim=True).values
        return per_pixel.mean(), None, per_pixel
    if not min_reprojection:
        identity = identity.mean(1, keepdim=True)
    # drawn in float32 whatever the errors' dtype, so a float64 run (a reference) breaks ties as a float32 one does
    noise = torch.randn(identity.shape, generator=generator, device=identity.device).to(identity.dtype)
    combined = torch.cat([identity + identity_noise * noise, reprojection], 1)
    per_pixel, index = combined.min(1, keepdim=True)
    return per_pixel.mean(), index >= identity.shape[1], per_pixel
