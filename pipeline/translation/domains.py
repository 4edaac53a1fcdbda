"""Which manifest frames form a CycleGAN's two domains and its held-out check.

Domain A is every **train** frame of ``day-clear``, domain B every train frame of the target's
condition (``TARGET_CONDITIONS``: night -> ``night``, rain -> ``day-rain``), targets *and* neighbour-only
frames: an unpaired GAN learns appearance, not geometry, and neighbours are real images of the same
condition (nuScenes sweeps, RobotCar triplet neighbours), so they add data at no cost. The **test**
frames of the same two conditions are held out for :func:`heldout_sets` (never trained on).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config import SOURCE_CONDITION, TARGET_CONDITIONS
from pipeline.data.errors import DataError

#: at most this many held-out images per domain enter the distance check and the sample grid
HELDOUT_MAX_IMAGES = 48


@dataclass(frozen=True)
class Domains:
    a_train: list[Path]  # day-clear train images
    b_train: list[Path]  # target-condition train images
    a_test: list[Path]  # held-out day-clear images (test split)
    b_test: list[Path]  # held-out target-condition images


def condition_of(target: str) -> str:
    if target not in TARGET_CONDITIONS:
        raise DataError(f"unknown translation target {target!r}; expected one of {sorted(TARGET_CONDITIONS)}")
    return TARGET_CONDITIONS[target]


def _paths(df: pd.DataFrame, frames_dir: Path, split: str, condition: str) -> list[Path]:
    rows = df[(df["split"] == split) & (df["condition"] == condition)].sort_values(["sequence", "timestamp_us"])
    return [frames_dir / p for p in rows["image"]]


def _spread(paths: list[Path], n: int) -> list[Path]:
    """At most ``n`` items evenly spaced over ``paths`` (deterministic)."""
    if len(paths) <= n:
        return paths
    idx = np.linspace(0, len(paths) - 1, n).round().astype(int)
    return [paths[i] for i in idx]


def domains(df: pd.DataFrame, frames_dir: Path, target: str) -> Domains:
    """The GAN's domains from a frame manifest; DataError if either training domain is empty."""
    condition = condition_of(target)
    d = Domains(
        a_train=_paths(df, frames_dir, "train", SOURCE_CONDITION),
        b_train=_paths(df, frames_dir, "train", condition),
        a_test=_spread(_paths(df, frames_dir, "test", SOURCE_CONDITION), HELDOUT_MAX_IMAGES),
        b_test=_spread(_paths(df, frames_dir, "test", condition), HELDOUT_MAX_IMAGES),
    )
    for name, paths, cond in (("A", d.a_train, SOURCE_CONDITION), ("B", d.b_train, condition)):
        if not paths:
            raise DataError(f"{frames_dir}: no train frames of condition {cond!r} (GAN domain {name})")
    return d
