"""Claims read from intervals (pipeline/evaluation/claims.py) and the unpaired bootstrap difference."""

import numpy as np
import pandas as pd
import pytest

from pipeline.evaluation.bootstrap import (
    Interval,
    PairedDifference,
    cluster_resampled_means,
    paired_difference,
    unpaired_difference,
)
from pipeline.evaluation.claims import (
    DOES_NOT_HOLD,
    HOLDS,
    UNDECIDED,
    Claim,
    Comparison,
    combine,
    compare_one,
    directional_verdict,
    evaluate_claims,
    paper_claims,
)


def _table(values_by_condition: dict[str, np.ndarray], a1_shift: float = 0.0) -> pd.DataFrame:
    rows = []
    for cond, values in values_by_condition.items():
        for i, v in enumerate(values):
            rows.append({"frame_id": f"{cond}-{i}", "condition": cond, "cap_m": 60, "abs_rel": float(v),
                         "a1": float(0.8 - v + a1_shift)})
    return pd.DataFrame(rows)


def _diff(low, high):
    return PairedDifference((low + high) / 2, Interval(low, high), 10)


def test_directional_verdict_hand_cases():
    assert directional_verdict(_diff(-0.03, -0.01), -1) == HOLDS
    assert directional_verdict(_diff(0.01, 0.03), -1) == DOES_NOT_HOLD
    assert directional_verdict(_diff(-0.01, 0.02), -1) == UNDECIDED
    assert directional_verdict(_diff(0.01, 0.03), +1) == HOLDS
    assert directional_verdict(_diff(-0.03, -0.01), +1) == DOES_NOT_HOLD
    with pytest.raises(ValueError):
        directional_verdict(_diff(0, 1), 0)


def test_combine():
    assert combine([HOLDS, HOLDS]) == HOLDS
    assert combine([HOLDS, UNDECIDED]) == UNDECIDED
    assert combine([HOLDS, UNDECIDED, DOES_NOT_HOLD]) == DOES_NOT_HOLD
    with pytest.raises(ValueError):
        combine([])


def test_unpaired_difference_constant_sets_is_exact():
    d = unpaired_difference([0.1] * 5, [0.3] * 8, 0.95, 200, 0)
    assert d.mean == pytest.approx(0.2)
    assert d.interval.low == pytest.approx(0.2) and d.interval.high == pytest.approx(0.2)
    assert d.images == 5 and d.decided


def test_unpaired_difference_is_seeded_and_wider_than_its_spread_allows():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.2, 0.05, 60), rng.normal(0.21, 0.05, 60)
    d1, d2 = (unpaired_difference(a, b, 0.95, 1000, 7) for _ in range(2))
    assert d1 == d2
    assert d1.interval.low < d1.mean < d1.interval.high
    # standard error of a difference of two means of 60 with sd 0.05: ~0.009 -> a 95 % width of ~0.036
    assert 0.02 < d1.interval.high - d1.interval.low < 0.06


def test_paired_comparison_verdicts():
    rng = np.random.default_rng(0)
    base = rng.uniform(0.1, 0.4, 50)
    tables = {"baseline": _table({"night": base}),
              "better": _table({"night": base - 0.02}),
              "worse": _table({"night": base + 0.02}),
              "noise": _table({"night": base + rng.normal(0, 0.02, 50)})}
    r = compare_one(Comparison("better", "night", y="baseline"), tables, 60, "abs_rel", ("a1",), 0.95, 500, 0)
    assert r.verdict == HOLDS and r.difference.mean == pytest.approx(-0.02)
    assert r.secondary["a1"].mean == pytest.approx(0.02)  # a1 = 0.8 - abs_rel here
    r = compare_one(Comparison("worse", "night", y="baseline"), tables, 60, "abs_rel", (), 0.95, 500, 0)
    assert r.verdict == DOES_NOT_HOLD
    r = compare_one(Comparison("noise", "night", y="baseline"), tables, 60, "abs_rel", (), 0.95, 500, 0)
    assert r.verdict == UNDECIDED
    # the a1 metric reads the same way round (higher is better)
    r = compare_one(Comparison("better", "night", y="baseline"), tables, 60, "a1", (), 0.95, 500, 0)
    assert r.verdict == HOLDS


def test_unpaired_comparison_worse_at_night():
    rng = np.random.default_rng(3)
    tables = {"md2_day": _table({"day": rng.uniform(0.1, 0.2, 40), "night": rng.uniform(0.3, 0.4, 40)})}
    r = compare_one(Comparison("md2_day", "night", than="day"), tables, 60, "abs_rel", (), 0.95, 500, 0)
    assert r.verdict == HOLDS and r.difference.mean > 0.1
    r = compare_one(Comparison("md2_day", "day", than="night"), tables, 60, "abs_rel", (), 0.95, 500, 0)
    assert r.verdict == DOES_NOT_HOLD


def test_paired_comparison_refuses_different_images():
    a = _table({"night": np.full(10, 0.2)})
    b = _table({"night": np.full(11, 0.2)})
    with pytest.raises(ValueError, match="different night images"):
        compare_one(Comparison("a", "night", y="b"), {"a": a, "b": b}, 60, "abs_rel", (), 0.95, 100, 0)


def test_comparison_needs_exactly_one_reference():
    with pytest.raises(ValueError):
        Comparison("a", "night")
    with pytest.raises(ValueError):
        Comparison("a", "night", y="b", than="day")


def test_paper_claims_full_best_compares_with_the_rows_run_and_missing_rows_are_not_run():
    claims = paper_claims(["night"], "day", roles=("baseline", "with_sd", "with_gcpa", "full"))
    full = next(c for c in claims if c.key == "full_best_night")
    assert [c.y for c in full.comparisons] == ["baseline", "with_sd", "with_gcpa"]
    base = np.linspace(0.2, 0.3, 30)
    tables = {r: _table({"day": base, "night": base + off}) for r, off in
              (("baseline", 0.0), ("with_sd", -0.01), ("with_gcpa", -0.01), ("full", -0.03))}
    results = {r.claim.key: r for r in evaluate_claims(claims, tables, 60, resamples=300)}
    assert results["day_trained_loses_night"].verdict == "not run"
    assert results["day_trained_loses_night"].missing == ("md2_day",)
    assert results["sd_helps_night"].verdict == HOLDS
    assert results["full_best_night"].verdict == HOLDS
    tables["full"] = _table({"day": base, "night": base - 0.005})  # beats baseline, loses to with_sd
    results = {r.claim.key: r for r in evaluate_claims(claims, tables, 60, resamples=300)}
    assert results["full_best_night"].verdict == DOES_NOT_HOLD


def test_claim_text_and_keys_are_unique():
    claims = paper_claims(["night", "rain"], "day-clear")
    assert len({c.key for c in claims}) == len(claims)
    assert all(isinstance(c, Claim) and c.comparisons for c in claims)


def test_cluster_bootstrap_known_answers():
    values = np.array([1.0, 1.0, 3.0, 3.0, 3.0])
    # one cluster: every resample is the full set -> the mean exactly
    assert np.allclose(cluster_resampled_means(values, ["a"] * 5, 50, 0), values.mean())
    # two clusters of constant values: each resample's mean is a size-weighted mix of 1 and 3
    means = cluster_resampled_means(values, ["a", "a", "b", "b", "b"], 400, 0)
    assert set(np.round(means, 6)) <= {1.0, 3.0, round(11 / 5, 6)}
    assert {1.0, 3.0} <= set(np.round(means, 6))
    with pytest.raises(ValueError, match="one cluster label per value"):
        cluster_resampled_means(values, ["a"] * 4, 10, 0)


def test_clustered_differences_are_wider_than_image_level_ones():
    rng = np.random.default_rng(5)
    shift = np.repeat(rng.normal(0, 0.02, 10), 20)  # 10 stretches of 20 frames that move together
    a = rng.uniform(0.1, 0.3, 200)
    b = a - 0.004 + shift + rng.normal(0, 0.002, 200)
    labels = np.repeat(np.arange(10), 20)
    iid = paired_difference(a, b, 0.95, 1000, 0)
    clustered = paired_difference(a, b, 0.95, 1000, 0, clusters=labels)
    assert (clustered.interval.high - clustered.interval.low) > 3 * (iid.interval.high - iid.interval.low)


def test_claims_with_clusters_decide_from_the_cluster_interval():
    rng = np.random.default_rng(2)
    base = rng.uniform(0.2, 0.3, 40)
    wobble = np.repeat(rng.normal(0, 0.03, 4), 10)  # 4 scenes, a scene-level effect much larger than the gain
    tables = {"baseline": _table({"night": base}), "with_sd": _table({"night": base - 0.01 + wobble})}
    clusters = {f"night-{i}": i // 10 for i in range(40)}
    comparison = Comparison("with_sd", "night", y="baseline")
    plain = compare_one(comparison, tables, 60, "abs_rel", (), 0.95, 1000, 0)
    clustered = compare_one(comparison, tables, 60, "abs_rel", (), 0.95, 1000, 0, clusters=clusters)
    assert clustered.image_level is not None and plain.image_level is None
    assert clustered.image_level.interval == plain.difference.interval
    assert clustered.difference.interval.high - clustered.difference.interval.low > \
        plain.difference.interval.high - plain.difference.interval.low
    with pytest.raises(ValueError, match="no cluster label"):
        compare_one(comparison, tables, 60, "abs_rel", (), 0.95, 100, 0, clusters={"night-0": 0})


def test_with_clusters_both_intervals_must_agree():
    rng = np.random.default_rng(9)
    base = rng.uniform(0.2, 0.3, 40)
    # a gain in one half (scene), a smaller loss in the other: image-level decided, 2 clusters not
    gain = np.concatenate([np.full(20, -0.02), np.full(20, 0.005)]) + rng.normal(0, 0.001, 40)
    tables = {"baseline": _table({"night": base}), "with_sd": _table({"night": base + gain})}
    comparison = Comparison("with_sd", "night", y="baseline")
    plain = compare_one(comparison, tables, 60, "abs_rel", (), 0.95, 2000, 0)
    assert plain.verdict == HOLDS
    one_cluster_per_half = {f"night-{i}": i // 20 for i in range(40)}
    clustered = compare_one(comparison, tables, 60, "abs_rel", (), 0.95, 2000, 0, clusters=one_cluster_per_half)
    assert clustered.verdict == UNDECIDED  # 2 clusters: one with the gain, one without


def test_test_time_translation_row_has_its_own_claims_and_stays_out_of_full_best():
    claims = paper_claims(["night"], "day")
    full = next(c for c in claims if c.key == "full_best_night")
    assert "md2_cyclegan" not in [c.y for c in full.comparisons]
    base = np.linspace(0.2, 0.3, 30)
    tables = {r: _table({"day": base, "night": base + off}) for r, off in
              (("md2_day", 0.2), ("md2_cyclegan", 0.1), ("full", 0.15))}
    results = {r.claim.key: r for r in evaluate_claims(claims, tables, 60, resamples=300)}
    assert results["test_time_translation_helps_night"].verdict == HOLDS
    assert results["full_beats_test_time_translation_night"].verdict == DOES_NOT_HOLD  # 0.15 worse than 0.10
    assert results["sd_helps_night"].verdict == "not run"
