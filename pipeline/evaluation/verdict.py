"""The project's one verdict rule: is a difference between two configurations decided by the noise that matters?

Two sources of noise decide whether a difference measured on the benchmark would come out the same again:

* **the test set**: images of one stretch of street or one scene are correlated, so the independent units are
  the *clusters* (stretches, scenes) of one condition, not the images;
* **training**: two runs of one configuration with different seeds differ (often by more than the effects the
  paper reports); rows trained with the same seed share data order and initial weights, so differences are
  *paired by seed*.

The rule (pure functions, no resampling):

1. For every seed ``s`` and cluster ``c`` take the mean per-image difference ``m[s, c]`` (``b - a`` on the same
   images for a paired comparison). The estimate is the mean of ``m`` (clusters weigh equally).
2. Its variance is the sum of a *seed* component, the variance over seeds of the per-seed means divided by the
   number of seeds, and a *cluster* component, the variance over clusters of the per-cluster means divided by
   the number of clusters. For the two-way layout ``m = mu + seed + cluster + interaction`` each component also
   carries the interaction's share once, so the sum is conservative (never smaller than the true variance in
   expectation).
3. The interval is ``mean +- t * se`` with Welch-Satterthwaite degrees of freedom for the sum of the components,
   but never more than the smallest df of a component holding at least 10 % of the variance (Satterthwaite
   alone is optimistic with few seeds: simulated 10.7 % false decisions at 2 seeds and 5 clusters).
4. A comparison is **decided** when the interval excludes 0; it is **cannot be decided** when it does not, and
   also, whatever the interval, when a condition has fewer clusters than :data:`MIN_CLUSTERS` (below it the rule
   is not calibrated: with two or three clusters a variance cannot be estimated well enough for any interval).
5. With one seed the seed component cannot be estimated: the interval then holds test-set noise only and the
   result says so (``training_noise_included`` false), and so does every label made from it (:data:`ONE_SEED`).
6. A claim over several comparisons ("Full is best": better than each other row) **holds** when every
   comparison holds at the chosen confidence (an intersection-union test: no correction needed), **does not
   hold** when at least one comparison goes the other way at the Bonferroni-corrected confidence
   ``1 - (1 - confidence) / m`` (so that "does not hold" is not made more likely by the number of comparisons),
   and cannot be decided otherwise.

:func:`false_decision_rate` simulates nulls with clustered and seed noise and runs them through this very rule;
``tests/test_verdict.py`` checks it decides falsely at most about ``1 - confidence`` of the time at the
project's designs and that it detects an effect of three standard errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Hashable, Sequence

import numpy as np
from scipy import stats

HOLDS = "holds"
DOES_NOT_HOLD = "does not hold"
UNDECIDED = "cannot be decided"
#: fewest clusters per condition at which the rule is calibrated (tests/test_verdict.py simulates its designs)
MIN_CLUSTERS = 5
#: a variance component with at least this share of the total bounds the degrees of freedom (see _interval)
SHARE_THAT_MATTERS = 0.1
#: what every interval, description and label of a one-seed comparison says (step 5)
ONE_SEED = "one seed: training noise is not in the interval"


@dataclass(frozen=True)
class Estimate:
    """A difference with its interval and where the interval's width comes from."""

    mean: float
    low: float
    high: float
    se: float
    df: float
    seeds: int
    clusters: int  # independent clusters (the smallest count of a condition for an unpaired comparison)
    seed_variance: float  # the seed component of se**2 (nan with one seed)
    cluster_variance: float  # the cluster component of se**2
    per_seed: tuple[float, ...] = field(default=())  # each seed's own mean difference

    @property
    def training_noise_included(self) -> bool:
        return self.seeds > 1


def _cluster_means(values: np.ndarray, clusters: Sequence[Hashable]) -> np.ndarray:
    """``(S, N)`` per-image values -> ``(S, K)`` per-cluster means (clusters in sorted label order)."""
    labels = np.asarray([str(c) for c in clusters])
    if values.ndim != 2 or values.shape[1] != len(labels):
        raise ValueError(f"values must be (seeds, images) with one cluster label per image, got {values.shape} and "
                         f"{len(labels)} labels")
    keys, inverse = np.unique(labels, return_inverse=True)
    sums = np.zeros((values.shape[0], len(keys)))
    np.add.at(sums.T, inverse, values.T)
    counts = np.bincount(inverse, minlength=len(keys))
    return sums / counts


def _components(m: np.ndarray) -> tuple[float, float, float, float]:
    """(seed variance of the mean, its df, cluster variance of the mean, its df) of an ``(S, K)`` table."""
    s, k = m.shape
    v_seed = float(np.var(m.mean(1), ddof=1) / s) if s > 1 else float("nan")
    v_cluster = float(np.var(m.mean(0), ddof=1) / k) if k > 1 else float("nan")
    return v_seed, s - 1, v_cluster, k - 1


def _interval(mean: float, parts: list[tuple[float, int]], confidence: float) -> tuple[float, float, float, float]:
    """(low, high, se, df) of ``mean`` with variance components ``[(variance, df), ...]`` (nan parts skipped)."""
    parts = [(v, d) for v, d in parts if np.isfinite(v) and d > 0]
    if not parts:
        return float("-inf"), float("inf"), float("inf"), 0.0
    var = sum(v for v, _ in parts)
    denom = sum(v * v / d for v, d in parts)
    df = var * var / denom if denom > 0 else float(sum(d for _, d in parts))
    # Satterthwaite's df is optimistic when a component that matters has few df (simulated: 10.7 % false
    # decisions with 2 seeds): never more df than the smallest component holding >= 10 % of the variance
    df = min([df] + [float(d) for v, d in parts if v >= SHARE_THAT_MATTERS * var])
    se = float(np.sqrt(var))
    half = float(stats.t.ppf(0.5 + confidence / 2, df)) * se if se > 0 else 0.0
    return mean - half, mean + half, se, float(df)


def paired_estimate(a: np.ndarray, b: np.ndarray, clusters: Sequence[Hashable], confidence: float = 0.95) -> Estimate:
    """``b - a`` for two configurations scored on the same images: ``a``, ``b`` are ``(seeds, images)`` (or 1-D
    for one seed), row ``s`` of both trained with seed ``s``; ``clusters`` labels each image."""
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    if a.shape != b.shape:
        raise ValueError(f"paired values must have one shape (seeds, images), got {a.shape} and {b.shape}")
    m = _cluster_means(b - a, clusters)
    v_seed, d_seed, v_cluster, d_cluster = _components(m)
    mean = float(m.mean())
    low, high, se, df = _interval(mean, [(v_seed, d_seed), (v_cluster, d_cluster)], confidence)
    return Estimate(mean, low, high, se, df, m.shape[0], m.shape[1], v_seed, v_cluster,
                    tuple(float(x) for x in m.mean(1)))


def unpaired_estimate(x: np.ndarray, clusters_x: Sequence[Hashable], y: np.ndarray, clusters_y: Sequence[Hashable],
                      confidence: float = 0.95) -> Estimate:
    """``mean(x) - mean(y)`` of one configuration on two image sets (e.g. night and day): ``(seeds, images)``
    arrays of the same seeds; the cluster components of both sets add up."""
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    if x.shape[0] != y.shape[0]:
        raise ValueError(f"both sets need the same seeds, got {x.shape[0]} and {y.shape[0]}")
    mx, my = _cluster_means(x, clusters_x), _cluster_means(y, clusters_y)
    per_seed = mx.mean(1) - my.mean(1)
    s = len(per_seed)
    v_seed = float(np.var(per_seed, ddof=1) / s) if s > 1 else float("nan")
    _, _, vx, dx = _components(mx)
    _, _, vy, dy = _components(my)
    mean = float(per_seed.mean())
    low, high, se, df = _interval(mean, [(v_seed, s - 1), (vx, dx), (vy, dy)], confidence)
    return Estimate(mean, low, high, se, df, s, min(mx.shape[1], my.shape[1]), v_seed, vx + vy,
                    tuple(float(v) for v in per_seed))


def decide(estimate: Estimate, claimed_sign: int, min_clusters: int = MIN_CLUSTERS) -> str:
    """``holds`` when the interval lies wholly on the claimed side of 0 (``claimed_sign`` +1: the difference is
    claimed positive, -1: negative), ``does not hold`` when wholly on the other side, otherwise, and whenever
    there are fewer than ``min_clusters`` clusters, ``cannot be decided``."""
    if claimed_sign not in (-1, 1):
        raise ValueError(f"claimed_sign must be +1 or -1, got {claimed_sign}")
    if estimate.clusters < min_clusters:
        return UNDECIDED
    if estimate.low * claimed_sign > 0 and estimate.high * claimed_sign > 0:
        return HOLDS
    if estimate.low * claimed_sign < 0 and estimate.high * claimed_sign < 0:
        return DOES_NOT_HOLD
    return UNDECIDED


def corrected_confidence(confidence: float, comparisons: int) -> float:
    """Bonferroni: the per-comparison confidence at which ``comparisons`` tests keep the family's error rate."""
    return 1.0 - (1.0 - confidence) / max(1, comparisons)


def combine(holds_verdicts: Sequence[str], against_verdicts: Sequence[str]) -> str:
    """A claim of several comparisons (module docstring, step 6): ``holds_verdicts`` decided at the claim's
    confidence, ``against_verdicts`` the same comparisons decided at :func:`corrected_confidence`."""
    if not holds_verdicts or len(holds_verdicts) != len(against_verdicts):
        raise ValueError("a claim needs at least one comparison, each decided at both confidences")
    if all(v == HOLDS for v in holds_verdicts):
        return HOLDS
    if any(v == DOES_NOT_HOLD for v in against_verdicts):
        return DOES_NOT_HOLD
    return UNDECIDED


def describe(estimate: Estimate, confidence: float = 0.95) -> str:
    """One line: the difference, its interval and what noise the interval includes."""
    noise = (f"{estimate.seeds} seeds x {estimate.clusters} clusters" if estimate.training_noise_included else
             f"{estimate.clusters} clusters, {ONE_SEED}")
    return (f"{estimate.mean:+.4f} [{estimate.low:+.4f}, {estimate.high:+.4f}] ({confidence:.0%}, t with "
            f"{estimate.df:.1f} df; {noise})")


def simulate_tables(rng: np.random.Generator, trials: int, seeds: int, clusters: int, images_per_cluster: int,
                    effect: float, seed_sd: float, cluster_sd: float, interaction_sd: float,
                    image_sd: float, within_cluster_rho: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """``trials`` simulated paired designs: per-image differences ``(trials, seeds, images)`` = effect + a seed
    offset + a cluster offset (heavy-tailed: Student t with 4 df, scaled to ``cluster_sd``) + a seed x cluster
    interaction + image noise correlated within a cluster (an AR(1) walk along the stretch with lag-1
    correlation ``within_cluster_rho``); and the cluster label of each image."""
    n = clusters * images_per_cluster
    cluster_of = np.repeat(np.arange(clusters), images_per_cluster)
    seed_off = rng.normal(0, seed_sd, (trials, seeds, 1))
    t4 = rng.standard_t(4, (trials, 1, clusters)) / np.sqrt(2.0)  # unit variance
    cluster_off = (cluster_sd * t4)[..., cluster_of]
    inter = rng.normal(0, interaction_sd, (trials, seeds, clusters))[..., cluster_of]
    walk = np.empty((trials, seeds, n))
    noise = rng.normal(0, image_sd, (trials, seeds, n))
    walk[..., 0] = noise[..., 0]
    scale = np.sqrt(1 - within_cluster_rho**2)
    for i in range(1, n):
        fresh = cluster_of[i] != cluster_of[i - 1]
        walk[..., i] = noise[..., i] if fresh else within_cluster_rho * walk[..., i - 1] + scale * noise[..., i]
    return effect + seed_off + cluster_off + inter + walk, cluster_of


def decision_rate(tables: np.ndarray, cluster_of: np.ndarray, confidence: float = 0.95,
                  min_clusters: int = MIN_CLUSTERS) -> float:
    """Share of simulated designs in which :func:`decide` says holds or does not hold (either side)."""
    zeros = np.zeros(tables.shape[1:])
    decided = 0
    for diff in tables:
        estimate = paired_estimate(zeros, diff, cluster_of, confidence)
        decided += decide(estimate, +1, min_clusters) != UNDECIDED
    return decided / len(tables)


def false_decision_rate(seeds: int, clusters: int, trials: int = 2000, seed: int = 0, **noise) -> float:
    """The share of null designs (no effect) that the rule decides, at the given seed and cluster counts."""
    rng = np.random.default_rng(seed)
    tables, cluster_of = simulate_tables(rng, trials, seeds, clusters, noise.pop("images_per_cluster", 10), 0.0,
                                         **noise)
    return decision_rate(tables, cluster_of)
