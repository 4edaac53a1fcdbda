"""Bootstrap confidence intervals of mean per-image metrics (pure functions).

The published tables average a per-image metric over the test images, so the uncertainty of a table entry
is that of a mean over images: :func:`mean_interval` resamples the images with replacement
(``resamples`` times) and takes the percentile interval of the resampled means (Efron's percentile
bootstrap). Consecutive frames of one drive are correlated and a model's training seed moves it too, so
this interval is optimistic: it treats every image as independent and leaves training noise out. It
describes one run's figure; whether two configurations differ is decided by
:mod:`pipeline.evaluation.verdict` (seeds x clusters of test images), never by these intervals.

Every draw comes from ``numpy.random.default_rng(seed)``; callers derive the seed from a param and the
name of what is resampled, so reruns give the same intervals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class Interval:
    low: float
    high: float

    def as_list(self) -> list[float]:
        return [self.low, self.high]


def _check(confidence: float, resamples: int) -> None:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples}")


def resampled_means(values: np.ndarray, resamples: int, seed: int) -> np.ndarray:
    """Means of ``resamples`` bootstrap resamples of ``values`` ``(n,)`` or ``(n, k)``: ``(resamples[, k])``."""
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0]
    if n == 0:
        raise ValueError("cannot bootstrap an empty sample")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(resamples, n))
    return values[idx].mean(axis=1)


def percentile_interval(samples: np.ndarray, confidence: float) -> Interval:
    """The central ``confidence`` interval of bootstrap ``samples`` (percentiles, linear interpolation)."""
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(np.asarray(samples, dtype=np.float64), [tail, 100.0 - tail])
    return Interval(float(low), float(high))


def mean_interval(values: Sequence[float], confidence: float, resamples: int, seed: int) -> Interval:
    """Percentile-bootstrap interval of the mean of ``values`` (module docstring). One value: ``[v, v]``."""
    _check(confidence, resamples)
    return percentile_interval(resampled_means(np.asarray(values, dtype=np.float64), resamples, seed), confidence)


def mean_intervals(
    rows: Sequence[dict], names: Sequence[str], confidence: float, resamples: int, seed: int
) -> dict[str, list[float]]:
    """``{name: [low, high]}`` of the means of several per-image metrics, from *one* set of resampled
    images (so the intervals of, e.g., abs_rel and a1 describe the same resamples); {} without rows."""
    _check(confidence, resamples)
    if not rows:
        return {}
    matrix = np.array([[float(r[n]) for n in names] for r in rows], dtype=np.float64)
    means = resampled_means(matrix, resamples, seed)
    return {n: percentile_interval(means[:, i], confidence).as_list() for i, n in enumerate(names)}
