"""The seven depth metrics of Eigen et al. (NIPS 2014) for one image, and their mean over images.

Definitions (``docs/reference/model.md`` §1.6, Monodepth2 ``evaluate_depth.py``; identical in ADDS,
RNW/STEPS ``evaluation/eval_robotcar.py`` and md4all ``utils/depth.py``), over the N valid pixels with
GT depth g and predicted depth p:

- ``abs_rel = mean(|g - p| / g)``, ``sq_rel = mean((g - p)^2 / g)``
- ``rmse = sqrt(mean((g - p)^2))``, ``rmse_log = sqrt(mean((ln g - ln p)^2))``
- ``a1, a2, a3`` = fraction of pixels with ``max(g/p, p/g) < 1.25, 1.25^2, 1.25^3`` (strict)

:func:`depth_metrics` is the order of operations of RNW/STEPS and md4all (docs/reference/datasets.md §1.7, §2.5):
valid = ``min_depth < g < max_depth`` (both bounds **strict**: RNW ``(gt > min) & (gt < max)``, md4all
``(gt_i > min_depth) & (gt_i < max_depth)``, Monodepth2's eigen split ``gt > 1e-3 & gt < 80``), then the
optional per-image median ratio ``median(g) / median(p)`` over the valid pixels, then ``p`` clamped to
``[min_depth, max_depth]``. ADDS's different order (scale over all GT, then cap) is composed from the
same pieces in :mod:`pipeline.evaluation.protocols`.

Every published table averages the per-image values over images (not over pooled pixels);
:func:`mean_metrics` does the same. All functions are pure (numpy in, numbers out).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

METRIC_NAMES = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
#: threshold accuracy base (Eigen et al. 2014): a_k counts max(g/p, p/g) < DELTA_BASE ** k
DELTA_BASE = 1.25
DELTA_POWERS = {"a1": 1, "a2": 2, "a3": 3}


@dataclass(frozen=True)
class Selection:
    """The pixels an image is scored on: GT and (scaled, clamped) predicted depth, and the ratio used."""

    gt: np.ndarray  # (N,) metres
    pred: np.ndarray  # (N,) metres
    ratio: float  # the median-scaling factor applied to pred (1.0 without scaling)


def _check_pair(gt: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gt = np.asarray(gt, dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64)
    if gt.shape != pred.shape:
        raise ValueError(f"GT {gt.shape} and prediction {pred.shape} must have the same shape")
    return gt, pred


def _check_prediction(pred: np.ndarray) -> None:
    if pred.size and not (np.all(np.isfinite(pred)) and np.all(pred > 0)):
        raise ValueError("predicted depth must be finite and > 0 on the valid pixels")


def error_metrics(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """The seven metrics of 1-D GT / prediction vectors (all entries valid and > 0; module docstring)."""
    g, p = _check_pair(gt, pred)
    if g.size == 0:
        raise ValueError("error_metrics needs at least one pixel")
    diff = g - p
    thresh = np.maximum(g / p, p / g)
    out = {
        "abs_rel": float(np.mean(np.abs(diff) / g)),
        "sq_rel": float(np.mean(diff**2 / g)),
        "rmse": float(np.sqrt(np.mean(diff**2))),
        "rmse_log": float(np.sqrt(np.mean((np.log(g) - np.log(p)) ** 2))),
    }
    for name, power in DELTA_POWERS.items():
        out[name] = float(np.mean(thresh < DELTA_BASE**power))
    return out


def median_ratio(gt: np.ndarray, pred: np.ndarray) -> float:
    """Per-image median scaling factor ``median(gt) / median(pred)`` (Monodepth2 mono evaluation)."""
    g, p = _check_pair(gt, pred)
    return float(np.median(g) / np.median(p))


def standard_selection(
    gt: np.ndarray, pred: np.ndarray, min_depth: float, max_depth: float, median_scaling: bool
) -> Optional[Selection]:
    """Mask ``min_depth < gt < max_depth``, median-scale on those pixels, clamp; None without valid pixels."""
    g, p = _check_pair(gt, pred)
    valid = (g > min_depth) & (g < max_depth)
    if not valid.any():
        return None
    g, p = g[valid], p[valid]
    _check_prediction(p)
    ratio = median_ratio(g, p) if median_scaling else 1.0
    return Selection(gt=g, pred=np.clip(p * ratio, min_depth, max_depth), ratio=ratio)


def scored(selection: Selection) -> dict[str, float]:
    """The metrics of a selection plus ``ratio`` and ``valid_pixels``."""
    return {**error_metrics(selection.gt, selection.pred), "ratio": selection.ratio,
            "valid_pixels": int(selection.gt.size)}


def depth_metrics(
    gt: np.ndarray, pred: np.ndarray, min_depth: float, max_depth: float, median_scaling: bool
) -> Optional[dict[str, float]]:
    """Metrics of ONE image (same-shape GT and predicted depth, GT 0 = no depth), or None if no pixel is valid.

    Returns the seven metrics plus ``ratio`` (the median-scaling factor, 1.0 without scaling) and
    ``valid_pixels``. Order of operations: module docstring.
    """
    selection = standard_selection(gt, pred, min_depth, max_depth, median_scaling)
    return None if selection is None else scored(selection)


def mean_metrics(per_image: Sequence[Optional[dict]]) -> dict[str, Optional[float]]:
    """Mean of each metric over images (the published protocol); None entries (no valid pixel) are skipped.

    Every metric is None when no image is left.
    """
    rows = [r for r in per_image if r is not None]
    if not rows:
        return {name: None for name in METRIC_NAMES}
    return {name: float(np.mean([r[name] for r in rows])) for name in METRIC_NAMES}


def ratio_summary(ratios: Sequence[float]) -> dict[str, Optional[float]]:
    """``median`` of the per-image scale ratios and ``std`` of ratio / median (Monodepth2's scale printout)."""
    r = np.asarray(ratios, dtype=np.float64)
    if r.size == 0:
        return {"ratio_median": None, "ratio_std": None}
    med = float(np.median(r))
    return {"ratio_median": med, "ratio_std": float(np.std(r / med))}


def binned_abs_rel_sums(gt: np.ndarray, pred: np.ndarray, edges: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Per GT-distance bin: the sum of ``|g - p| / g`` and the pixel count (numpy histogram bins: ``[a, b)``,
    the last one ``[a, b]``; pixels outside the edges are left out). Summing over images and dividing
    gives the pixel-pooled abs_rel of each bin."""
    g, p = _check_pair(gt, pred)
    edges = np.asarray(edges, dtype=np.float64)
    sums, _ = np.histogram(g, bins=edges, weights=np.abs(g - p) / g)
    counts, _ = np.histogram(g, bins=edges)
    return sums, counts.astype(np.int64)
