"""Bootstrap intervals (pipeline/evaluation/bootstrap.py): known answers, seeding, paired vs unpaired."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.evaluation.bootstrap import mean_interval, percentile_interval, resampled_means


def test_constant_values_give_a_point_interval_and_one_value_is_its_own_interval():
    assert mean_interval([0.2] * 30, 0.95, 500, 0).as_list() == pytest.approx([0.2, 0.2])
    assert mean_interval([0.7], 0.95, 100, 0).as_list() == pytest.approx([0.7, 0.7])


def test_percentile_interval_hand_computed():
    # 0..100: the 2.5th and 97.5th percentiles with linear interpolation are 2.5 and 97.5
    assert percentile_interval(np.arange(101.0), 0.95).as_list() == pytest.approx([2.5, 97.5])
    assert percentile_interval(np.arange(101.0), 0.5).as_list() == pytest.approx([25.0, 75.0])


def test_same_seed_same_interval_other_seed_other_interval():
    values = np.random.default_rng(1).normal(0.3, 0.1, 80)
    a, b = mean_interval(values, 0.95, 1000, 7), mean_interval(values, 0.95, 1000, 7)
    assert a == b
    assert mean_interval(values, 0.95, 1000, 8) != a


def test_width_matches_the_normal_theory_for_a_large_sample():
    values = np.random.default_rng(2).normal(1.0, 2.0, 400)
    ci = mean_interval(values, 0.95, 4000, 0)
    expected = 2 * 1.96 * values.std() / np.sqrt(values.size)
    assert ci.high - ci.low == pytest.approx(expected, rel=0.1)
    assert ci.low < values.mean() < ci.high


def test_resampled_means_shape_and_columns():
    values = np.stack([np.arange(10.0), np.arange(10.0) * 2], axis=1)
    means = resampled_means(values, 50, 0)
    assert means.shape == (50, 2)
    assert np.allclose(means[:, 1], 2 * means[:, 0])  # the same images are drawn for every column
    with pytest.raises(ValueError):
        resampled_means(np.zeros(0), 10, 0)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError):
        mean_interval([1.0, 2.0], 1.0, 10, 0)
    with pytest.raises(ValueError):
        mean_interval([1.0, 2.0], 0.95, 0, 0)
