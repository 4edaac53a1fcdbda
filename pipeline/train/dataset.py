"""The torch dataset of training samples: images resized to the network size, augmentation drawn
from ``(seed, epoch, sample)`` so the data do not depend on worker count or on where a run resumed.

An item is addressed by ``(row, view, epoch)`` (see :mod:`pipeline.train.sampler`). It holds

- ``hard``: the hard target view, jittered (depth-net input, Eq. 5-6),
- ``easy_aug``: the easy target, previous, next frames, jittered (pose net and easy depth branch),
- ``easy``: the same un-jittered (photometric target and sources, Eq. 7-8; smoothness edges),
- ``K``/``inv_K``: 4x4 intrinsics at the network size, ``T_world_cam``: (3, 4, 4) target/prev/next,
- ``translated``: whether the hard view is a translation (L_sd applies, Eq. 9),
- ``translation_m``: ego translation norms to prev / next (velocity supervision).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch
from torch.utils.data import Dataset

from pipeline.config import IDENTITY_VIEW, AugmentConfig
from pipeline.data.images import load_rgb
from pipeline.train.augment import colour_jitter, draw_augmentation, flip_intrinsics, flip_pose
from pipeline.train.samples import SLOTS


def scaled_intrinsics(row: pd.Series, size: tuple[int, int]) -> tuple[float, float, float, float]:
    """Intrinsics of the stored image resized to ``size``, pixel centres at integers: u' = (u + 0.5) s - 0.5."""
    sx, sy = size[0] / float(row["width"]), size[1] / float(row["height"])
    return row["fx"] * sx, row["fy"] * sy, (row["cx"] + 0.5) * sx - 0.5, (row["cy"] + 0.5) * sy - 0.5


def _k_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    k = np.eye(4)
    k[0, 0], k[1, 1], k[0, 2], k[1, 2] = fx, fy, cx, cy
    return k


class ImageCache:
    """Decoded, resized images by path, up to ``budget_bytes`` (first come, first kept; no eviction).

    An epoch reads every sample's three easy frames and its hard view again; keeping them decoded at
    the network size saves the PNG/JPEG decode and resize (~0.15 s per batch of 8 on 2 CPU cores at
    192x96). The images are read-only, so the cache cannot change what a step sees."""

    def __init__(self, budget_bytes: int) -> None:
        self.budget = budget_bytes
        self.used = 0
        self.images: dict[str, np.ndarray] = {}

    def get(self, path: str | Path, size: tuple[int, int]) -> np.ndarray:
        key = str(path)
        image = self.images.get(key)
        if image is None:
            image = load_rgb(path, size)
            if self.used + image.nbytes <= self.budget:
                image.setflags(write=False)
                self.images[key] = image
                self.used += image.nbytes
        return image


class TrainDataset(Dataset):
    def __init__(
        self,
        table: pd.DataFrame,
        poses: dict[str, np.ndarray],
        hard: dict[str, list[str]],
        size: tuple[int, int],
        augment: AugmentConfig,
        seed: int,
        augment_enabled: bool = True,
        cache_bytes: int = 0,
    ) -> None:
        self.table = table.reset_index(drop=True)
        self.poses = poses
        self.hard = hard
        self.size = size
        self.augment = augment
        self.seed = seed
        self.augment_enabled = augment_enabled
        self.cache = ImageCache(cache_bytes)

    def __len__(self) -> int:
        return len(self.table)

    def __getitem__(self, key: tuple[int, str, int]) -> dict[str, torch.Tensor]:
        row_i, view, epoch = key
        row = self.table.iloc[row_i]
        rng = np.random.default_rng([self.seed, epoch, row_i])
        draw = draw_augmentation(self.augment, rng, self.augment_enabled)
        easy = np.stack([self.cache.get(row[f"easy_{s}"], self.size) for s in SLOTS])
        hard = easy[0] if view == IDENTITY_VIEW else self.cache.get(self.hard[view][row_i], self.size)
        fx, fy, cx, cy = scaled_intrinsics(row, self.size)
        poses = np.stack([self.poses[s][row_i] for s in SLOTS])
        if draw.flip:
            easy, hard = easy[:, :, ::-1], hard[:, ::-1]
            fx, fy, cx, cy = flip_intrinsics(fx, fy, cx, cy, self.size[0])
            poses = np.stack([flip_pose(p) for p in poses])
        easy_t = torch.from_numpy(np.ascontiguousarray(easy)).permute(0, 3, 1, 2)
        hard_t = torch.from_numpy(np.array(hard, dtype=np.float32, order="C")).permute(2, 0, 1)  # a copy
        if draw.colour is not None:
            easy_aug, hard_aug = colour_jitter(easy_t, draw.colour), colour_jitter(hard_t, draw.colour)
        else:
            easy_aug, hard_aug = easy_t, hard_t
        k = _k_matrix(fx, fy, cx, cy)
        return {
            "hard": hard_aug.contiguous(),
            "easy_aug": easy_aug.contiguous(),
            "easy": easy_t.contiguous(),
            "K": torch.from_numpy(k).float(),
            "inv_K": torch.from_numpy(np.linalg.inv(k)).float(),
            "T_world_cam": torch.from_numpy(poses).double(),
            "translated": torch.tensor(view != IDENTITY_VIEW),
            "translation_m": torch.tensor([row["translation_prev_m"], row["translation_next_m"]], dtype=torch.float32),
            "index": torch.tensor(row_i),
        }
