"""Bootstrap confidence intervals of mean per-image metrics, and paired differences (pure functions).

The published tables average a per-image metric over the test images, so the uncertainty of a table entry
is that of a mean over images: :func:`mean_interval` resamples the images with replacement
(``resamples`` times) and takes the percentile interval of the resampled means (Efron's percentile
bootstrap). Consecutive frames of one drive are correlated, so on a test set of few stretches the
interval is optimistic: it treats every image as independent.

Two models scored on the *same* images are compared with :func:`paired_difference`: the resampled image
indices are shared, so the interval is that of the mean per-image difference ``b - a`` (the right test
for an ablation: it removes the between-image variance both models share). A difference whose interval
excludes 0 is reported as decided at that confidence.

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


@dataclass(frozen=True)
class PairedDifference:
    """Mean of ``b - a`` over the shared images, its interval, and whether the interval excludes 0."""

    mean: float
    interval: Interval
    images: int

    @property
    def decided(self) -> bool:
        return self.interval.low > 0 or self.interval.high < 0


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


def cluster_resampled_means(values: np.ndarray, clusters: Sequence, resamples: int, seed: int) -> np.ndarray:
    """Means of ``resamples`` cluster-bootstrap resamples: whole clusters (a scene, a stretch of consecutive
    frames) are drawn with replacement, as many as there are, and the mean is over every image of the drawn
    clusters. Correlated images of one cluster then move together, which an image-level bootstrap ignores."""
    values = np.asarray(values, dtype=np.float64)
    labels = np.asarray(clusters)
    if values.shape[0] != labels.shape[0]:
        raise ValueError(f"need one cluster label per value, got {labels.shape[0]} for {values.shape[0]}")
    if values.shape[0] == 0:
        raise ValueError("cannot bootstrap an empty sample")
    _, inverse = np.unique(labels, return_inverse=True)
    k = int(inverse.max()) + 1
    sums = np.bincount(inverse, weights=values, minlength=k)
    counts = np.bincount(inverse, minlength=k).astype(np.float64)
    idx = np.random.default_rng(seed).integers(0, k, size=(resamples, k))
    return sums[idx].sum(axis=1) / counts[idx].sum(axis=1)


def _resampled(values: np.ndarray, clusters: Sequence | None, resamples: int, seed: int) -> np.ndarray:
    if clusters is None:
        return resampled_means(values, resamples, seed)
    return cluster_resampled_means(values, clusters, resamples, seed)


def percentile_interval(samples: np.ndarray, confidence: float) -> Interval:
    """The central ``confidence`` interval of bootstrap ``samples`` (percentiles, linear interpolation)."""
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(np.asarray(samples, dtype=np.float64), [tail, 100.0 - tail])
    return Interval(float(low), float(high))


def mean_interval(values: Sequence[float], confidence: float, resamples: int, seed: int) -> Interval:
    """Percentile-bootstrap interval of the mean of ``values`` (module docstring). One value: ``[v, v]``."""
    _check(confidence, resamples)
    return percentile_interval(resampled_means(np.asarray(values, dtype=np.float64), resamples, seed), confidence)


def paired_difference(
    a: Sequence[float], b: Sequence[float], confidence: float, resamples: int, seed: int,
    clusters: Sequence | None = None,
) -> PairedDifference:
    """Mean and paired-bootstrap interval of ``b - a`` for per-image values of two models on the same images
    (``a[i]`` and ``b[i]`` are the same image); with ``clusters`` (one label per image) a cluster bootstrap."""
    _check(confidence, resamples)
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired values must be two 1-D arrays of one length, got {a.shape} and {b.shape}")
    diff = b - a
    interval = percentile_interval(_resampled(diff, clusters, resamples, seed), confidence)
    return PairedDifference(float(diff.mean()), interval, int(diff.size))


def unpaired_difference(
    a: Sequence[float], b: Sequence[float], confidence: float, resamples: int, seed: int,
    clusters_a: Sequence | None = None, clusters_b: Sequence | None = None,
) -> PairedDifference:
    """Mean and bootstrap interval of ``mean(b) - mean(a)`` for two *different* image sets (e.g. a model's day
    and night test images): each set is resampled on its own (seeds ``seed`` and ``seed + 1``). ``images``
    is the smaller set's size. When the two sets are positively correlated (the same places by day and by
    night) this interval is wider than a paired one would be, so a decided difference stays decided. With
    ``clusters_*`` (one label per value) each set is cluster-bootstrapped."""
    _check(confidence, resamples)
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or b.ndim != 1:
        raise ValueError(f"unpaired values must be 1-D arrays, got {a.shape} and {b.shape}")
    samples = _resampled(b, clusters_b, resamples, seed + 1) - _resampled(a, clusters_a, resamples, seed)
    interval = percentile_interval(samples, confidence)
    return PairedDifference(float(b.mean() - a.mean()), interval, int(min(a.size, b.size)))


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
