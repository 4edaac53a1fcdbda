"""The GCPA prompt figures over the test images, per condition, and whether the prompt mix changes with it.

While the test images go through the net, :class:`PromptEvaluation` takes each batch's GCPA forward
(:mod:`pipeline.models.prompt_diagnostics`, which defines every figure) and sorts its images by condition.
Per condition, the figures are those of that module with the condition's test images in place of a batch:
entropy, top weight, logit and cosine range (means over the images and heads), the weights' and the prompt
path's std across the condition's images, the mean magnitudes of the prompt path and of the feature, and
``mean_weights``: the condition's mean mix (averaged over images, then heads; N values summing to 1).

Mix distance (``mix_distance``): for each condition other than the reference (the first one: ``day`` /
``day-clear``), the total variation between the two conditions' mean mixes, per head then averaged over heads
(:func:`pipeline.models.prompt_diagnostics.total_variation`; 0: the night images get the day images' prompt
mix, 1: disjoint mixes). Beside it:

- ``ci``: the ``eval.confidence`` percentile-bootstrap interval, each condition resampled on its own by whole
  clusters (:mod:`pipeline.evaluation.clusters`; by image when no cluster labels are given). A distance is
  never negative, so the interval never reaches 0, even for two conditions with the same mix.
- ``null_high``: what the distance reaches by chance when the two conditions share one mix: the
  ``eval.confidence`` quantile of the distance over random reassignments of the pooled clusters to the two
  conditions (a permutation test, cluster counts kept). A distance above it says the mix differs; at or below
  it, the data cannot tell the two conditions' mixes apart. ``p_value``: the share of reassignments whose
  distance reaches the observed one; ``p_min``: the smallest p the clusters allow (the observed split and,
  for equal counts, its mirror among the C(a + b, a) splits): few clusters cannot give a small p whatever
  the mixes (3 + 3 clusters: 0.1).

Seeds come from ``eval.bootstrap_seed``, ``"prompt"`` and the condition (reruns give the same intervals).
"""

from __future__ import annotations

import math
from typing import Hashable, Mapping, Optional, Sequence

import numpy as np
import torch

from pipeline.config.evaluation import EvalConfig
from pipeline.evaluation.bootstrap import percentile_interval
from pipeline.models.prompt_diagnostics import (
    ElementMoments,
    PromptForward,
    PromptRecorder,
    across_images_std,
    logit_range,
    path_figures,
    top_weight,
    total_variation,
    weight_entropy,
)
from pipeline.utils.hashing import stable_seed

#: per-image selection figures, each the mean over heads (pipeline.models.prompt_diagnostics)
IMAGE_FIGURES = ("entropy", "top_weight", "logit_range", "cosine_range")
#: a reassignment whose distance is within this of the observed one counts as reaching it (rounding)
DISTANCE_TOLERANCE = 1e-12


class ConditionPrompts:
    """The prompt figures of one condition's test images, accumulated batch by batch."""

    def __init__(self) -> None:
        self.frame_ids: list[str] = []
        self.weights: list[np.ndarray] = []  # (k, N) per image
        self.figures: dict[str, list[float]] = {name: [] for name in IMAGE_FIGURES}
        self.path, self.feature = ElementMoments(), ElementMoments()

    def add(self, forward: PromptForward, rows: Sequence[int], frame_ids: Sequence[str]) -> None:
        w = forward.weights[list(rows)]
        spread = logit_range(w)
        per_image = {"entropy": weight_entropy(w), "top_weight": top_weight(w), "logit_range": spread,
                     "cosine_range": spread / forward.scale.reshape(1, -1)}
        for name, values in per_image.items():
            self.figures[name] += values.mean(1).tolist()
        self.weights += list(w.double().cpu().numpy())
        self.frame_ids += list(frame_ids)
        self.path.add(forward.path[list(rows)])
        self.feature.add(forward.feature[list(rows)])

    def summary(self) -> dict:
        weights = np.stack(self.weights)
        std = across_images_std(torch.from_numpy(weights))
        return {"images": len(self.frame_ids),
                **{name: float(np.mean(v)) for name, v in self.figures.items()},
                **({"weights_std": std} if std is not None else {}),
                "mean_weights": [float(v) for v in weights.mean(axis=(0, 1))],
                **path_figures(self.path.mean_abs(), self.path.std(), self.feature.mean_abs(), self.feature.std())}


class PromptEvaluation:
    """GCPA's figures over the test set: :meth:`add_batch` after each forward, :meth:`summary` at the end."""

    def __init__(self, recorder: PromptRecorder, conditions: Sequence[str]) -> None:
        self.recorder = recorder
        self.conditions = tuple(conditions)
        self.groups = {c: ConditionPrompts() for c in self.conditions}
        self.scale: Optional[np.ndarray] = None

    def add_batch(self, frame_ids: Sequence[str], conditions: Sequence[str]) -> None:
        """Sort the images of the forward just run (one batch: ``frame_ids`` and their conditions, in order)."""
        forwards = self.recorder.take()
        if len(forwards) != 1:
            raise RuntimeError(f"expected one GCPA forward per test batch, saw {len(forwards)}")
        forward = forwards[0]
        self.scale = forward.scale.double().cpu().numpy()
        for condition in dict.fromkeys(conditions):
            rows = [i for i, c in enumerate(conditions) if c == condition]
            self.groups[condition].add(forward, rows, [frame_ids[i] for i in rows])

    def summary(self, cfg: EvalConfig, clusters: Optional[Mapping[str, Hashable]] = None) -> dict:
        """The ``prompt`` block of the metrics (module docstring); {} before any batch."""
        seen = [c for c in self.conditions if self.groups[c].frame_ids]
        if not seen or self.scale is None:
            return {}
        reference = seen[0]
        n = self.groups[reference].weights[0].shape[-1]
        return {
            "module": "gcpa", "prompts": n, "heads": int(self.scale.size), "entropy_max": float(np.log(n)),
            "scale": {"mean": float(self.scale.mean()), "min": float(self.scale.min()),
                      "max": float(self.scale.max())},
            "conditions": {c: self.groups[c].summary() for c in seen},
            "reference": reference,
            "mix_distance": {c: mix_distance(self.groups[reference], self.groups[c], cfg, clusters, c)
                             for c in seen[1:]},
            "resampled": "clusters" if clusters is not None else "images",
        }


def _labels(group: ConditionPrompts, clusters: Optional[Mapping[str, Hashable]]) -> list[str]:
    """Cluster label of each image (its frame id when it has none, i.e. its own cluster)."""
    return [str(clusters.get(f, f)) if clusters is not None else f for f in group.frame_ids]


def cluster_sums(weights: np.ndarray, labels: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per cluster, the sum of the per-image mixes ``(n, k, N)`` flattened to ``(clusters, k N)``, and its image
    count ``(clusters,)`` (clusters in sorted label order)."""
    _, inverse = np.unique(np.asarray(labels), return_inverse=True)
    sums = np.zeros((int(inverse.max()) + 1, int(np.prod(weights.shape[1:]))))
    np.add.at(sums, inverse, weights.reshape(weights.shape[0], -1))
    return sums, np.bincount(inverse, minlength=sums.shape[0]).astype(np.float64)


def _group_means(times: np.ndarray, sums: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Mean mix of each row of ``times`` (how often each cluster is in the group): ``(rows, k N)``."""
    return (times @ sums) / (times @ counts)[:, None]


def resampled_mixes(weights: np.ndarray, labels: Sequence[str], resamples: int, seed: int) -> np.ndarray:
    """Cluster-bootstrap means of per-image mixes ``(n, k, N)``: ``(resamples, k, N)``. Each resample draws as many
    clusters as there are, with replacement, and averages every image of the drawn clusters (the frames of one
    stretch move together); every prompt's weight is averaged over the same draw, so each mean mix sums to 1."""
    sums, counts = cluster_sums(weights, labels)
    k = sums.shape[0]
    draws = np.random.default_rng(seed).integers(0, k, size=(resamples, k))
    times = np.zeros((resamples, k))
    np.add.at(times, (np.arange(resamples)[:, None], draws), 1.0)
    return _group_means(times, sums, counts).reshape(resamples, *weights.shape[1:])


def _distances(mix_a: np.ndarray, mix_b: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Row-wise :func:`total_variation` of flattened mixes ``(rows, k N)`` of per-image ``shape`` (k, N)."""
    a, b = mix_a.reshape(-1, *shape), mix_b.reshape(-1, *shape)
    return 0.5 * np.abs(a - b).sum(-1).mean(-1)


def permuted_distances(a: np.ndarray, labels_a: Sequence[str], b: np.ndarray, labels_b: Sequence[str],
                       resamples: int, seed: int) -> np.ndarray:
    """The mix distance after each of ``resamples`` random reassignments of the pooled clusters of ``a`` and
    ``b`` (per-image mixes (n, k, N)) to two groups of their original cluster counts: ``(resamples,)``."""
    labels = [f"a:{x}" for x in labels_a] + [f"b:{x}" for x in labels_b]
    sums, counts = cluster_sums(np.concatenate([a, b]), labels)
    k, k_a = sums.shape[0], len(set(labels_a))
    rng = np.random.default_rng(seed)
    in_a = np.zeros((resamples, k))
    for r in range(resamples):
        in_a[r, rng.permutation(k)[:k_a]] = 1.0
    return _distances(_group_means(in_a, sums, counts), _group_means(1.0 - in_a, sums, counts), a.shape[1:])


def mix_distance(reference: ConditionPrompts, other: ConditionPrompts, cfg: EvalConfig,
                 clusters: Optional[Mapping[str, Hashable]], name: str) -> dict:
    """Total variation between the two conditions' mean mixes, its interval and its permutation null."""
    a, b = np.stack(reference.weights), np.stack(other.weights)
    labels_a, labels_b = _labels(reference, clusters), _labels(other, clusters)
    observed = total_variation(a.mean(0), b.mean(0))
    seed = stable_seed(cfg.bootstrap_seed, "prompt", name)
    boot_a = resampled_mixes(a, labels_a, cfg.bootstrap_resamples, stable_seed(cfg.bootstrap_seed, "prompt", "ref"))
    boot_b = resampled_mixes(b, labels_b, cfg.bootstrap_resamples, seed)
    boot = _distances(boot_a, boot_b, a.shape[1:])
    null = permuted_distances(a, labels_a, b, labels_b, cfg.bootstrap_resamples, seed + 1)
    k_a, k_b = len(set(labels_a)), len(set(labels_b))
    return {"total_variation": observed, "ci": percentile_interval(boot, cfg.confidence).as_list(),
            "null_high": float(np.quantile(null, cfg.confidence)),
            "p_value": float((null >= observed - DISTANCE_TOLERANCE).mean()),
            "p_min": (2 if k_a == k_b else 1) / math.comb(k_a + k_b, k_a), "clusters": [k_a, k_b]}
