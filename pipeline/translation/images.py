"""Image files <-> uint8 RGB arrays <-> network tensors in [-1, 1].

The original normalises with ``ToTensor`` then ``Normalize(0.5, 0.5)`` (docs/reference/model.md §4): ``x / 127.5 - 1``.
Outputs map back with ``(y + 1) * 127.5``, rounded (the original truncates; rounding is unbiased).
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
import torch.nn.functional as F

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
#: same JPEG settings as the nuScenes extractor (quality 95, 4:4:4, baseline), so a translated JPEG
#: loses no more than the original did
JPEG_PARAMS = [
    cv2.IMWRITE_JPEG_QUALITY, 95,
    cv2.IMWRITE_JPEG_PROGRESSIVE, 0,
    cv2.IMWRITE_JPEG_OPTIMIZE, 0,
    cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444,
]
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 3]


class ImageError(ValueError):
    """An image file that is missing, undecodable or of an unexpected size."""


def encode_rgb(image: np.ndarray, suffix: str) -> bytes:
    """Encode an RGB uint8 image as PNG or JPEG (chosen by ``suffix``) with fixed, deterministic settings."""
    suffix = suffix.lower()
    params = JPEG_PARAMS if suffix in (".jpg", ".jpeg") else PNG_PARAMS
    ok, buf = cv2.imencode(suffix if suffix in IMAGE_SUFFIXES else ".png", image[..., ::-1], params)
    if not ok:  # pragma: no cover - cv2 failure
        raise ImageError(f"cv2 failed to encode a {suffix} image")
    return buf.tobytes()


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """(B, H, W, 3) or (H, W, 3) uint8 -> (B, 3, H, W) float32 in [-1, 1]."""
    arr = np.asarray(images)
    if arr.ndim == 3:
        arr = arr[None]
    t = torch.from_numpy(np.ascontiguousarray(arr)).permute(0, 3, 1, 2).float()
    return t / 127.5 - 1.0


def to_uint8(tensor: torch.Tensor) -> np.ndarray:
    """(B, 3, H, W) in [-1, 1] -> (B, H, W, 3) uint8 (rounded, clipped)."""
    t = ((tensor.detach().float().cpu() + 1.0) * 127.5).round().clamp(0, 255)
    return t.to(torch.uint8).permute(0, 2, 3, 1).numpy()


def pad_to_multiple(x: torch.Tensor, multiple: int) -> tuple[torch.Tensor, tuple[int, int]]:
    """Reflect-pad (B, C, H, W) on the bottom/right to multiples of ``multiple``; returns the original (H, W)."""
    h, w = x.shape[-2:]
    ph, pw = (-h) % multiple, (-w) % multiple
    if ph or pw:
        x = F.pad(x, (0, pw, 0, ph), mode="reflect" if min(h, w) > max(ph, pw) else "replicate")
    return x, (h, w)
