"""Pure loss functions: photometric (Eq. 2-3, 8), edge-aware smoothness (Eq. 16), self-distillation (Eq. 9)
and weak velocity supervision. Weights and the sum over scales (the total loss) are the trainer's."""

from pipeline.losses.distillation import self_distillation_loss
from pipeline.losses.photometric import (
    errors_against,
    photometric_error,
    photometric_errors,
    reprojection_loss,
    select_reprojection,
    ssim_dissimilarity,
)
from pipeline.losses.smoothness import edge_aware_smoothness
from pipeline.losses.ssim import LocalStatistics, local_statistics, ssim_dissimilarity_to
from pipeline.losses.velocity import velocity_loss

__all__ = [
    "LocalStatistics",
    "edge_aware_smoothness",
    "errors_against",
    "local_statistics",
    "photometric_error",
    "photometric_errors",
    "reprojection_loss",
    "select_reprojection",
    "self_distillation_loss",
    "ssim_dissimilarity",
    "ssim_dissimilarity_to",
    "velocity_loss",
]
