"""`promptmono report --exps` (a table from `dvc exp show --json`) and the demo's depth table."""

from __future__ import annotations

import json

from pipeline.evaluation.experiments import comparison_markdown, experiment_rows
from pipeline.evaluation.tables import depth_table


def _metrics(abs_rel: float) -> dict:
    return {
        "day": {"40m": {"abs_rel": abs_rel, "a1": 0.8}, "counts": {"40m": {"images": 3}}},
        "night": {"40m": {"abs_rel": abs_rel + 0.1, "a1": 0.7}},
        "baselines": {"flat": {"day": {"40m": {"abs_rel": 0.6, "a1": 0.2}}, "night": {"40m": {"abs_rel": 0.61}}},
                      "mean_depth": {"day": {"40m": {"abs_rel": 0.3}}}},
        "model": {"prompt_module": "gcpa", "steps": 60},
    }


def _entry(rev: str, name, gcpa: bool, abs_rel: float, experiments=None) -> dict:
    return {"rev": rev, "name": name, "data": {
        "params": {"params.yaml": {"data": {"model": {"gcpa": gcpa, "prompt": "gcpa"}, "train": {"data": "day"}}}},
        "metrics": {"metrics/robotcar.json": {"data": _metrics(abs_rel)},
                    "metrics/train/robotcar.json": {"data": {"steps": 60}}}},
        "experiments": experiments}


SHOW = [
    _entry("workspace", None, True, 0.25),
    _entry("abc123", "main", True, 0.25, experiments=[{"revs": [_entry("def456", "no-gcpa", False, 0.21)]}]),
]


def test_experiment_rows_flatten_branches_and_experiments():
    rows = experiment_rows(json.loads(json.dumps(SHOW)))
    assert [r["name"] for r in rows] == ["workspace", "main", "no-gcpa"]
    assert rows[2]["params"]["model"]["gcpa"] is False
    assert rows[2]["metrics"]["metrics/robotcar.json"]["night"]["40m"]["abs_rel"] == 0.31


def test_comparison_table_has_switches_metrics_and_baselines():
    text = comparison_markdown(experiment_rows(SHOW))
    lines = text.strip().splitlines()
    header = lines[0]
    assert "model.gcpa" in header and "robotcar day 40m abs_rel" in header and "robotcar night 40m a1" in header
    assert "train/robotcar" not in header  # only the per-dataset evaluation files
    no_gcpa = next(line for line in lines if line.startswith("| no-gcpa"))
    assert "| False |" in no_gcpa and "0.210" in no_gcpa and "0.310" in no_gcpa
    flat = next(line for line in lines if "baseline: flat" in line)
    assert "0.600" in flat and "0.610" in flat
    assert any("baseline: mean_depth" in line and "0.300" in line for line in lines)


def test_depth_table_lists_every_condition_and_cap_with_baselines():
    text = depth_table("robotcar", _metrics(0.25))
    assert "prompt_module gcpa" in text and "steps 60" in text
    day = next(line for line in text.splitlines() if line.startswith("day "))
    assert "0.250" in day and "0.600" in day and "0.300" in day
    assert any(line.startswith("night") and "0.350" in line for line in text.splitlines())
