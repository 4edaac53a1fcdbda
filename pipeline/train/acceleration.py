"""Optional speed-ups of the training step that leave what it computes unchanged up to float rounding.

``compiled(net)``: the depth net through ``torch.compile`` (TorchInductor: fused element-wise kernels around
the oneDNN / cuDNN convolutions; the same call on CPU and CUDA). The first steps of a run pay the
compilation (cached on disk for the next run of the same shapes).
"""

from __future__ import annotations

import torch
from torch import nn


def compiled(net: nn.Module) -> nn.Module:
    """``net`` compiled with TorchInductor; parameters, buffers and state_dict are ``net``'s own."""
    return torch.compile(net)
