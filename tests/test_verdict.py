"""The one verdict rule (pipeline/evaluation/verdict.py): hand-computed intervals, and its calibration on simulated
nulls with clustered and seed noise at the project's designs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from pipeline.evaluation import verdict as V


def test_paired_estimate_hand_computed_two_seeds_three_clusters():
    # per-image differences b - a; clusters x (2 images), y (1), z (1)
    a = np.zeros((2, 4))
    b = np.array([[1.0, 3.0, 4.0, 6.0], [2.0, 2.0, 0.0, 8.0]])
    e = V.paired_estimate(a, b, ["x", "x", "y", "z"])
    m = np.array([[2.0, 4.0, 6.0], [2.0, 0.0, 8.0]])  # cluster means per seed
    assert e.mean == pytest.approx(m.mean())  # 11/3
    v_seed = np.var(m.mean(1), ddof=1) / 2  # per-seed means 4 and 10/3
    v_cluster = np.var(m.mean(0), ddof=1) / 3  # per-cluster means 2, 2, 7
    assert e.seed_variance == pytest.approx(v_seed) and e.cluster_variance == pytest.approx(v_cluster)
    var = v_seed + v_cluster
    satterthwaite = var**2 / (v_seed**2 / 1 + v_cluster**2 / 2)
    df = min(satterthwaite, 2.0)  # the cluster component (df 2) holds > 10 % of the variance
    assert e.df == pytest.approx(df)
    half = stats.t.ppf(0.975, df) * np.sqrt(var)
    assert (e.low, e.high) == pytest.approx((e.mean - half, e.mean + half))
    assert e.per_seed == pytest.approx((4.0, 10 / 3)) and e.seeds == 2 and e.clusters == 3


def test_one_seed_has_no_seed_component_and_says_so():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=30), rng.normal(size=30) + 0.5
    clusters = np.repeat(np.arange(6), 5)
    e = V.paired_estimate(a, b, clusters)
    cluster_means = np.array([(b - a)[clusters == c].mean() for c in range(6)])
    assert np.isnan(e.seed_variance) and e.df == pytest.approx(5.0)
    assert e.se == pytest.approx(np.std(cluster_means, ddof=1) / np.sqrt(6))
    assert not e.training_noise_included and "training noise is not in the interval" in V.describe(e)


def test_unpaired_estimate_adds_both_sets_cluster_components():
    x = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [2.0, 2.0, 4.0, 4.0, 6.0, 6.0]])
    y = np.array([[0.0, 1.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    e = V.unpaired_estimate(x, [0, 0, 1, 1, 2, 2], y, ["p", "p", "q", "q"])
    mx = np.array([[1.5, 3.5, 5.5], [2.0, 4.0, 6.0]])
    my = np.array([[0.5, 0.5], [1.0, 1.0]])
    per_seed = mx.mean(1) - my.mean(1)
    assert e.per_seed == pytest.approx(tuple(per_seed)) and e.mean == pytest.approx(per_seed.mean())
    vx, vy = np.var(mx.mean(0), ddof=1) / 3, np.var(my.mean(0), ddof=1) / 2
    assert e.cluster_variance == pytest.approx(vx + vy) and e.clusters == 2


def test_decide_sides_and_too_few_clusters():
    def est(low, high, clusters=10):
        return V.Estimate((low + high) / 2, low, high, 1.0, 5.0, 5, clusters, 0.0, 1.0)

    assert V.decide(est(-0.3, -0.1), -1) == V.HOLDS  # claimed negative (lower abs_rel), interval below 0
    assert V.decide(est(0.1, 0.3), -1) == V.DOES_NOT_HOLD
    assert V.decide(est(-0.1, 0.3), -1) == V.UNDECIDED
    assert V.decide(est(0.1, 0.3), +1) == V.HOLDS
    assert V.decide(est(-0.3, -0.1, clusters=V.MIN_CLUSTERS - 1), -1) == V.UNDECIDED


def test_combine_is_intersection_union_for_holds_and_bonferroni_for_does_not_hold():
    h, d, u = V.HOLDS, V.DOES_NOT_HOLD, V.UNDECIDED
    assert V.combine([h, h, h], [h, h, u]) == h
    assert V.combine([h, d, h], [h, u, h]) == u  # against Full only at the uncorrected level: not enough
    assert V.combine([h, d, h], [h, d, h]) == d
    assert V.corrected_confidence(0.95, 3) == pytest.approx(1 - 0.05 / 3)


# designs: (seeds, clusters per condition) the benchmark uses, and the noise the claims need to survive
DESIGNS = [(5, 17), (5, 12), (3, 17), (2, 5), (1, 17)]
NOISE = {"seed_sd": 0.008, "cluster_sd": 0.008, "interaction_sd": 0.004, "image_sd": 0.02}


@pytest.mark.parametrize("seeds,clusters", DESIGNS)
def test_on_simulated_nulls_the_rule_decides_falsely_at_most_six_percent(seeds, clusters):
    noise = NOISE | ({"seed_sd": 0.0} if seeds == 1 else {})  # one seed: only test-set noise is covered
    rate = V.false_decision_rate(seeds, clusters, trials=1200, seed=seeds * 100 + clusters, **noise)
    assert rate <= 0.06, rate


def test_heavy_seed_noise_with_few_seeds_stays_calibrated():
    """Satterthwaite's df alone decided 10.7 % of such nulls; the df bound keeps the rule at its level."""
    rate = V.false_decision_rate(2, 5, trials=1500, seed=7, seed_sd=0.02, cluster_sd=0.005, interaction_sd=0.002,
                                 image_sd=0.02)
    assert rate <= 0.06, rate


@pytest.mark.parametrize("seeds,clusters,power", [(5, 17, 0.5), (1, 17, 0.75)])
def test_it_detects_an_effect_of_three_standard_errors(seeds, clusters, power):
    noise = NOISE | ({"seed_sd": 0.0} if seeds == 1 else {})
    tables, cluster_of = V.simulate_tables(np.random.default_rng(1), 800, seeds, clusters, 10, 0.0, **noise)
    zeros = np.zeros(tables.shape[1:])
    true_se = np.std([V.paired_estimate(zeros, t, cluster_of).mean for t in tables])
    tables, cluster_of = V.simulate_tables(np.random.default_rng(2), 800, seeds, clusters, 10, 3 * true_se, **noise)
    assert V.decision_rate(tables, cluster_of) >= power
