"""SSIM dissimilarity on a 3x3 window (Wang et al. 2004), computed the way Monodepth2 does (docs/reference/model.md
§1.4: both images reflection-padded by one pixel, local means and (co)variances from a 3x3 average pool).

Per pixel and channel, with ``mu`` the local mean over the reflection-padded 3x3 window and
``sigma_x = mu(x^2) - mu_x^2``, ``sigma_xy = mu(x y) - mu_x mu_y``:

    SSIM = (2 mu_x mu_y + C1) (2 sigma_xy + C2) / ((mu_x^2 + mu_y^2 + C1) (sigma_x + sigma_y + C2))

and the dissimilarity is ``clamp((1 - SSIM) / 2, 0, 1)``. The target ``y`` of a training step is data (no
gradient), so its statistics (:class:`LocalStatistics`) are computed once and shared by every image compared
with it.

The local mean is :class:`BoxMean`, an autograd function: two 3-tap sums along rows and columns, and as its
backward their adjoint (zero-padded 3-tap sums with the reflected terms folded back onto the second and
second-to-last rows and columns). Same values as ``AvgPool2d(3, 1)(ReflectionPad2d(1)(x))`` to float rounding
(bit-identical to sums of the padded image's shifted slices); the backward costs a few passes over the image
instead of one zero-filled padded copy per slice plus the reflection pad's scatter.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

# SSIM stabilisers C1 = (K1 L)^2, C2 = (K2 L)^2 with K1 = 0.01, K2 = 0.03 (Wang et al. 2004) and dynamic range
# L = 1 (images in [0, 1]).
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
SSIM_WINDOW = 3  # local window (px), Monodepth2's AvgPool2d(3, 1) after ReflectionPad2d(1)
_WINDOW_AREA = SSIM_WINDOW * SSIM_WINDOW


def _three_tap_sum(x: torch.Tensor, dim: int, reflect: bool) -> torch.Tensor:
    """``x[i-1] + x[i] + x[i+1]`` along ``dim``, summed in that order (as the padded image's shifted slices).

    ``reflect``: the neighbours outside are reflected (``x[-1] = x[1]``, ``x[n] = x[n-2]``), the forward
    sum; otherwise they are zero and the reflected terms are folded back (``+x[0]`` at 1, ``+x[n-1]`` at
    n-2), the adjoint of the reflected sum."""
    n = x.shape[dim]
    out = x.clone()
    out.narrow(dim, 1, n - 1).add_(x.narrow(dim, 0, n - 1))
    out.narrow(dim, 0, n - 1).add_(x.narrow(dim, 1, n - 1))
    if reflect:
        out.narrow(dim, 0, 1).add_(x.narrow(dim, 1, 1))
        out.narrow(dim, n - 1, 1).add_(x.narrow(dim, n - 2, 1))
    else:
        out.narrow(dim, 1, 1).add_(x.narrow(dim, 0, 1))
        out.narrow(dim, n - 2, 1).add_(x.narrow(dim, n - 1, 1))
    return out


def _box_mean(x: torch.Tensor) -> torch.Tensor:
    return _three_tap_sum(_three_tap_sum(x, -2, reflect=True), -1, reflect=True) / _WINDOW_AREA


def _box_mean_adjoint(g: torch.Tensor) -> torch.Tensor:
    return _three_tap_sum(_three_tap_sum(g / _WINDOW_AREA, -1, reflect=False), -2, reflect=False)


class BoxMean(torch.autograd.Function):
    """The mean over the reflection-padded 3x3 window of every pixel of ``(..., H, W)`` (H, W >= 2)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        if min(x.shape[-2:]) < 2:
            raise ValueError(f"box mean: a reflected 3x3 window needs H, W >= 2, got {tuple(x.shape[-2:])}")
        return _box_mean(x)

    @staticmethod
    def backward(ctx, g: torch.Tensor) -> torch.Tensor:
        return _box_mean_adjoint(g)


def box_mean(x: torch.Tensor) -> torch.Tensor:
    """Monodepth2's ``AvgPool2d(3, 1)(ReflectionPad2d(1)(x))`` over the last two dimensions (any leading ones)."""
    return BoxMean.apply(x)


@dataclass(frozen=True)
class LocalStatistics:
    """SSIM's local statistics of the image the others are compared with (``y``): ``mean`` = mu_y and
    ``variance`` = sigma_y per pixel and channel. They depend on that image alone."""

    image: torch.Tensor
    mean: torch.Tensor
    variance: torch.Tensor


def local_statistics(image: torch.Tensor) -> LocalStatistics:
    """The :class:`LocalStatistics` of ``image`` ``(..., C, H, W)``, in its dtype (the caller upcasts)."""
    mu = box_mean(image)
    return LocalStatistics(image, mu, box_mean(image * image) - mu * mu)


def ssim_dissimilarity_to(x: torch.Tensor, reference: LocalStatistics) -> torch.Tensor:
    """``clamp((1 - SSIM(x, y)) / 2, 0, 1)`` per pixel and channel of ``x`` ``(..., C, H, W)`` against the image
    ``y`` whose statistics are ``reference`` (broadcast over ``x``'s leading dimensions)."""
    y, mu_y, sigma_y = reference.image, reference.mean, reference.variance
    mu_x = box_mean(x)
    sigma_x = box_mean(x * x) - mu_x * mu_x
    sigma_xy = box_mean(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * sigma_xy + SSIM_C2)
    den = (mu_x * mu_x + mu_y * mu_y + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2)
    return torch.clamp((1 - num / den) / 2, 0, 1)
