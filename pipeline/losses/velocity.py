"""Weak velocity supervision: the predicted translation's length against the measured ego motion.

The paper's "v" rows (weak velocity supervision after PackNet-SfM, as md4all uses it; docs/reference/datasets.md §2.6):
the pose network's translation between two frames should be as long as the camera's GT displacement between
them, which fixes the metric scale.
"""

from __future__ import annotations

import torch

from pipeline.losses._precision import upcast


def velocity_loss(translation: torch.Tensor, target_norm: torch.Tensor) -> torch.Tensor:
    """``mean | ||t|| - s |`` over samples with a finite target, a scalar.

    ``translation`` ``(B, 3)`` is the predicted camera translation (metres) between the two frames and
    ``target_norm`` ``(B,)`` the measured ego translation (metres, speed x time). Samples whose target is
    NaN/inf (no odometry) are ignored; with none left the loss is exactly 0, attached to the graph.
    """
    (translation,) = upcast(translation)
    target = torch.as_tensor(target_norm, device=translation.device).to(translation.dtype).reshape(-1)
    finite = torch.isfinite(target)
    if not finite.any():
        return translation.sum() * 0
    pred = torch.linalg.vector_norm(translation[finite], dim=-1)
    return (pred - target[finite]).abs().mean()
