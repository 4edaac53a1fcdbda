"""Extracted split sizes beside the protocols' published ones."""

from __future__ import annotations

import json

from pipeline.data import published
from pipeline.data.manifest import read_frames
from pipeline.evaluation.testset import read_test_set


def test_compare_counts_checks_every_published_split_and_warns_on_differences():
    extracted = {("test", "day-clear"): 451, ("test", "night"): 400, ("train", "day-clear"): 21932}
    checks = published.compare_counts("robotcar_adds", extracted)
    assert {(c.split, c.condition) for c in checks} == set(published.PUBLISHED_COUNTS["robotcar_adds"])
    by = {(c.split, c.condition): c for c in checks}
    assert by["test", "day-clear"].matches and by["train", "day-clear"].matches
    assert not by["test", "night"].matches and by["train", "night"].extracted == 0  # absent -> 0
    report = published.count_report("robotcar_adds", checks)
    assert len(report["warnings"]) == 2
    assert report["warnings"][0].startswith("test night: 400 frames extracted, 411 published (robotcar_adds: ADDS")
    assert published.compare_counts(None, extracted) == [] and published.compare_counts("nope", extracted) == []


def test_md4all_counts_are_the_fact_sheet_numbers():
    counts = {k: v[0] for k, v in published.PUBLISHED_COUNTS["nuscenes_md4all"].items()}
    assert counts == {("train", "md4all"): 15129, ("test", "day-clear"): 4449, ("test", "night"): 602,
                      ("test", "day-rain"): 968}
    assert sum(v for (split, _), v in counts.items() if split == "test") == 6019  # the official val keyframes


def test_robotcar_extraction_records_counts_and_the_report_notes_them(tiny_robotcar):
    frames = tiny_robotcar["frames"]
    summary = json.loads((frames / "summary.json").read_text())
    block = summary["published_counts"]
    assert block["protocol"] == "robotcar_adds"  # setting M
    checks = {(c["split"], c["condition"]): c for c in block["checks"]}
    df = tiny_robotcar["df"]
    n_test_night = int(((df["split"] == "test") & (df["condition"] == "night") & (df["role"] == "target")).sum())
    assert checks["test", "night"]["extracted"] == n_test_night and checks["test", "night"]["published"] == 411
    assert len(block["warnings"]) == 4  # the tiny world matches nothing
    _, meta = read_frames(frames / "frames.parquet")
    assert meta["published_counts"] == block
    test_set = read_test_set(frames, "robotcar")
    assert len(test_set.count_warnings) == 2 and all(w.startswith("test ") for w in test_set.count_warnings)
