"""Pure loss functions: photometric (Eq. 2-3, 8), edge-aware smoothness (Eq. 16), self-distillation (Eq. 9)
and weak velocity supervision. Weights and the sum over scales (the total loss) are the trainer's."""

from pipeline.losses.distillation import self_distillation_loss
from pipeline.losses.photometric import errors_against, photometric_error, reprojection_loss, ssim_dissimilarity
from pipeline.losses.smoothness import edge_aware_smoothness
from pipeline.losses.velocity import velocity_loss

__all__ = [
    "edge_aware_smoothness",
    "errors_against",
    "photometric_error",
    "reprojection_loss",
    "self_distillation_loss",
    "ssim_dissimilarity",
    "velocity_loss",
]
