"""Paired experiment comparisons (pipeline/evaluation/paired.py): verdicts on hand-made per-image tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.evaluation.paired import compare, paired_markdown


def _table(abs_rel: np.ndarray, a1: np.ndarray, condition: str = "night", cap: float = 60.0, ids=None) -> pd.DataFrame:
    ids = list(range(len(abs_rel))) if ids is None else ids
    return pd.DataFrame({"frame_id": ids, "condition": condition, "cap_m": cap, "abs_rel": abs_rel, "a1": a1})


def test_a_consistent_gain_is_decided_and_a_coin_flip_is_not():
    rng = np.random.default_rng(0)
    base_abs = rng.uniform(0.1, 0.5, 40)
    base_a1 = rng.uniform(0.5, 0.9, 40)
    better = _table(base_abs - 0.02, base_a1 + 0.01)
    rows = compare("exp", better, _table(base_abs, base_a1), 0.95, 1000, 0)
    by_metric = {r.metric: r for r in rows}
    assert by_metric["abs_rel"].difference.mean == pytest.approx(-0.02)
    assert by_metric["abs_rel"].verdict == "better" and by_metric["a1"].verdict == "better"
    worse = compare("exp", _table(base_abs + 0.02, base_a1 - 0.01), _table(base_abs, base_a1), 0.95, 1000, 0)
    assert {r.verdict for r in worse} == {"worse"}
    signs = np.where(np.arange(40) % 2 == 0, 1.0, -1.0)
    mixed = compare("exp", _table(base_abs + 0.05 * signs, base_a1), _table(base_abs, base_a1), 0.95, 1000, 0)
    assert {r.metric: r.verdict for r in mixed}["abs_rel"] == "undecided"


def test_only_shared_images_are_paired_per_condition_and_cap():
    base = pd.concat([_table(np.full(4, 0.3), np.full(4, 0.7), "day", 40.0),
                      _table(np.full(4, 0.4), np.full(4, 0.6), "night", 40.0)])
    exp = pd.concat([_table(np.full(3, 0.2), np.full(3, 0.8), "day", 40.0, ids=[0, 1, 9]),
                     _table(np.full(4, 0.4), np.full(4, 0.6), "night", 40.0)])
    rows = compare("exp", exp, base, 0.95, 200, 0)
    day = next(r for r in rows if r.condition == "day" and r.metric == "abs_rel")
    night = next(r for r in rows if r.condition == "night" and r.metric == "abs_rel")
    assert day.difference.images == 2 and day.unmatched == 3  # ids 2, 3 (baseline only) and 9 (experiment only)
    assert day.difference.mean == pytest.approx(-0.1) and day.verdict == "better"
    assert night.difference.mean == 0 and night.verdict == "undecided"
    text = paired_markdown("robotcar", "base", rows, 0.95)
    assert "| exp | day | 40 m | abs_rel | 0.300 | 0.200 | -0.100 |" in text and "3 unmatched" in text


def test_missing_columns_are_named():
    bad = pd.DataFrame({"frame_id": [1], "condition": ["day"], "cap_m": [40.0], "abs_rel": [0.2]})
    with pytest.raises(ValueError, match="a1"):
        compare("exp", bad, _table(np.array([0.2]), np.array([0.8]), "day", 40.0), 0.95, 10, 0)
