"""The torch device a command runs on (``--device``): auto picks CUDA when it is available."""

from __future__ import annotations

from typing import Optional

import torch


class DeviceError(ValueError):
    """A ``--device`` this machine cannot provide (a one-line error for the CLI)."""


def resolve_device(name: Optional[str]) -> torch.device:
    """``auto`` (CUDA when available) | cpu | cuda | cuda:N; DeviceError for CUDA on a machine without it."""
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError as e:
        raise DeviceError(f"device {name!r}: not a torch device ({e}); use auto, cpu, cuda or cuda:N") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise DeviceError(f"device {name!r}: CUDA is not available here (use --device cpu)")
    return device
