"""The torch device a command runs on (``--device``): auto picks CUDA when it is available."""

from __future__ import annotations

from typing import Optional

import torch

from pipeline.data.errors import DataError


def resolve_device(name: Optional[str]) -> torch.device:
    """``auto`` (CUDA when available) | cpu | cuda | cuda:N; DataError for CUDA on a machine without it."""
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise DataError(f"device {name!r}: CUDA is not available here (use --device cpu)")
    return device
