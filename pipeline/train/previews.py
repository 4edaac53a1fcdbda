"""Depth previews for dvclive: the hard input above its colour-mapped disparity."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from pipeline.utils.colour import colourise


def preview(image: torch.Tensor, disp: torch.Tensor) -> np.ndarray:
    """(3, H, W) image in [0, 1] and (1, h, w) disparity -> (2H, W, 3) uint8 panel."""
    img = (image.detach().float().clamp(0, 1).permute(1, 2, 0).cpu().numpy() * 255).astype(np.uint8)
    d = disp.detach().float()[0].cpu().numpy()
    if d.shape != img.shape[:2]:
        d = cv2.resize(d, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_LINEAR)
    return np.concatenate([img, colourise(d)], 0)
