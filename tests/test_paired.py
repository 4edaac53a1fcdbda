"""`report --exps --baseline`'s comparisons (pipeline/evaluation/paired.py): the one verdict rule on small per-image
tables with clusters and seeds."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.evaluation.paired import compare, paired_markdown


def _table(abs_rel, a1, condition: str = "night", cap: float = 60.0, ids=None, per_cluster: int = 4,
           seed=None) -> pd.DataFrame:
    ids = list(range(len(abs_rel))) if ids is None else ids
    table = pd.DataFrame({"frame_id": ids, "condition": condition, "cap_m": cap, "abs_rel": abs_rel, "a1": a1,
                          "cluster": [f"run/{int(i) // per_cluster}" for i in ids]})
    return table if seed is None else table.assign(seed=seed)


def _cluster_offsets(n_clusters: int, per_cluster: int, sd: float, seed: int) -> np.ndarray:
    return np.repeat(np.random.default_rng(seed).normal(0, sd, n_clusters), per_cluster)


def test_a_consistent_gain_is_better_a_loss_worse_and_a_coin_flip_undecided():
    rng = np.random.default_rng(0)
    base_abs, base_a1 = rng.uniform(0.1, 0.5, 40), rng.uniform(0.5, 0.9, 40)
    wobble = _cluster_offsets(10, 4, 0.002, 1)
    rows = compare("exp", _table(base_abs - 0.02 + wobble, base_a1 + 0.01 - wobble), _table(base_abs, base_a1),
                   0.95, baseline_name="base")
    by_metric = {r.metric: r for r in rows}
    assert by_metric["abs_rel"].result.estimate.mean == pytest.approx(-0.02 + wobble.mean())
    assert by_metric["abs_rel"].result.estimate.clusters == 10
    assert by_metric["abs_rel"].verdict == "better (one seed: training noise is not in the interval)"
    assert by_metric["a1"].verdict == "better (one seed: training noise is not in the interval)"
    worse = compare("exp", _table(base_abs + 0.02 + wobble, base_a1 - 0.01), _table(base_abs, base_a1), 0.95,
                    baseline_name="base")
    assert {r.verdict for r in worse} == {"worse (one seed: training noise is not in the interval)"}
    signs = np.repeat(np.where(np.arange(10) % 2 == 0, 1.0, -1.0), 4)  # whole clusters gain or lose
    mixed = compare("exp", _table(base_abs + 0.05 * signs, base_a1), _table(base_abs, base_a1), 0.95,
                    baseline_name="base")
    mixed_abs_rel = {r.metric: r.verdict for r in mixed}["abs_rel"]
    assert mixed_abs_rel == "cannot be decided (one seed: training noise is not in the interval)"


def test_one_stretch_of_images_cannot_be_decided_however_consistent_the_difference():
    """The demo: 20 frames of one stretch, +0.001 on every image (an image-level bootstrap said **worse**)."""
    base = np.linspace(0.2, 0.3, 20)
    rows = compare("exp", _table(base + 0.001, 0.8 - base, per_cluster=20), _table(base, 0.8 - base, per_cluster=20),
                   0.95, baseline_name="base")
    r = next(r for r in rows if r.metric == "abs_rel")
    assert r.result.estimate.mean == pytest.approx(0.001) and r.result.estimate.clusters == 1
    assert r.verdict == "cannot be decided (1 cluster < 5; one seed: training noise is not in the interval)"
    text = paired_markdown("robotcar", "base", rows, 0.95)
    assert "| exp | night | 60 m | abs_rel |" in text
    assert "cannot be decided (1 cluster < 5; one seed: training noise is not in the interval)" in text
    assert "**worse**" not in text and "none (no spread to estimate)" in text


def test_seeds_are_paired_and_every_seeds_difference_is_printed():
    base = np.linspace(0.2, 0.3, 24)
    # seed s moves both configurations by s / 100; the experiment's own effect is -0.010 and -0.012
    exp = pd.concat([_table(base + s / 100 - d + _cluster_offsets(6, 4, 0.001, s), 0.8 - base, seed=s)
                     for s, d in ((0, 0.010), (1, 0.012))])
    ref = pd.concat([_table(base + s / 100, 0.8 - base, seed=s) for s in (0, 1, 2)])
    rows = compare("exp", exp, ref, 0.95, baseline_name="base")
    r = next(r for r in rows if r.metric == "abs_rel")
    assert r.result.seeds == (0, 1) and r.result.left_out == {"base": (2,)}
    offsets = [_cluster_offsets(6, 4, 0.001, s).mean() for s in (0, 1)]
    assert r.result.estimate.per_seed == pytest.approx((-0.010 + offsets[0], -0.012 + offsets[1]))
    assert r.result.estimate.seeds == 2 and r.result.estimate.training_noise_included
    text = paired_markdown("robotcar", "base", rows, 0.95)
    line = next(x for x in text.splitlines() if "| abs_rel |" in x)
    assert f"seed 0 {r.result.estimate.per_seed[0]:+.4f}, seed 1 {r.result.estimate.per_seed[1]:+.4f}" in line
    assert "(base seeds 2 unpaired)" in line and "| 2 x 6 (24) |" in line
    assert f"{r.result.rows[1].mean:.4f} ± {r.result.rows[1].seed_sd:.4f}" in line  # baseline mean ± seed sd
    assert "one seed" not in r.verdict


def test_only_shared_images_are_paired_per_condition_and_cap():
    base = pd.concat([_table(np.linspace(0.3, 0.4, 20), np.full(20, 0.7), "day", 40.0),
                      _table(np.full(20, 0.4), np.full(20, 0.6), "night", 40.0, ids=list(range(100, 120)))])
    day_ids = list(range(2, 20)) + [90]
    exp = pd.concat([_table(np.linspace(0.3, 0.4, 20)[2:].tolist() + [0.2], np.full(19, 0.8), "day", 40.0,
                            ids=day_ids),
                     _table(np.full(20, 0.4), np.full(20, 0.6), "night", 40.0, ids=list(range(100, 120)))])
    exp.loc[exp["condition"] == "day", "abs_rel"] -= 0.1
    rows = compare("exp", exp, base, 0.95, baseline_name="base")
    day = next(r for r in rows if r.condition == "day" and r.metric == "abs_rel")
    night = next(r for r in rows if r.condition == "night" and r.metric == "abs_rel")
    assert day.images == 18 and day.unmatched == 3  # ids 0, 1 (baseline only) and 90 (experiment only)
    assert day.result.estimate.mean == pytest.approx(-0.1)
    assert day.verdict == "better (one seed: training noise is not in the interval)"
    assert night.result.estimate.mean == 0
    assert night.verdict == "cannot be decided (one seed: training noise is not in the interval)"
    text = paired_markdown("robotcar", "base", rows, 0.95)
    assert "| exp | day | 40 m | abs_rel |" in text and "3 unmatched" in text


def test_missing_columns_are_named():
    bad = pd.DataFrame({"frame_id": [1], "condition": ["day"], "cap_m": [40.0], "abs_rel": [0.2]})
    with pytest.raises(ValueError, match="a1"):
        compare("exp", bad, _table(np.array([0.2]), np.array([0.8]), "day", 40.0), 0.95, baseline_name="base")
    no_clusters = _table(np.full(10, 0.2), np.full(10, 0.8)).drop(columns="cluster")
    with pytest.raises(ValueError, match="cluster"):
        compare("exp", no_clusters, no_clusters, 0.95, baseline_name="base")
