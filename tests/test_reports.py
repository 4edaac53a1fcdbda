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


# --- report --exps --baseline: configurations of seeds, clusters, the verdict rule ---------------------------

def _seed_entry(rev: str, name: str, gcpa: bool, seed: int) -> dict:
    params = {"model": {"gcpa": gcpa, "prompt": "gcpa"}, "train": {"data": "translated", "seed": seed}}
    return {"rev": rev, "name": name, "data": {"params": {"params.yaml": {"data": params}},
                                               "metrics": {"metrics/robotcar.json": {"data": _metrics(0.2)}}}}


def _per_image(effect: float, seed: int, clusters: bool = True):
    import numpy as np
    import pandas as pd

    base = np.linspace(0.2, 0.3, 30) + seed / 100  # seed s moves every row alike (shared data order)
    wobble = np.repeat(np.random.default_rng(seed).normal(0, 0.001, 6), 5) if effect else 0.0
    table = pd.DataFrame({"frame_id": [str(1000 + i) for i in range(30)], "condition": "night", "cap_m": 60.0,
                          "abs_rel": base + effect + wobble, "a1": 0.8 - base - effect})
    return table.assign(cluster=[f"run/{i // 5}" for i in range(30)]) if clusters else table


def _baseline_section(monkeypatch, tables: dict, frames: str = "/nonexistent/{dataset}") -> str:
    from pipeline.config import EvalConfig
    from pipeline.evaluation import experiments
    from stages.report import _paired_section

    monkeypatch.setattr(experiments, "per_image_table", lambda rev, path: tables.get(rev))
    show = [{"rev": "main", "name": "main", "data": {}, "experiments": [{"revs": [
        _seed_entry("b0", "base", False, 0), _seed_entry("b1", "base-s1", False, 1),
        _seed_entry("f0", "full", True, 0), _seed_entry("f1", "full-s1", True, 1),
        _seed_entry("g0", "gcpa-only", True, 0)]}]}]
    return _paired_section(experiments.experiment_rows(show), "base", "reports/{dataset}_per_image.csv", frames,
                           EvalConfig(), ["robotcar"])


def test_report_baseline_pairs_seed_runs_and_decides_with_clusters(monkeypatch):
    tables = {"b0": _per_image(0.0, 0), "b1": _per_image(0.0, 1), "f0": _per_image(-0.02, 0),
              "f1": _per_image(-0.025, 1), "g0": _per_image(0.03, 0)}
    text = _baseline_section(monkeypatch, tables)
    full = next(line for line in text.splitlines() if line.startswith("| full | night | 60 m | abs_rel |"))
    per_seed = [(tables[f"f{s}"]["abs_rel"] - tables[f"b{s}"]["abs_rel"]).mean() for s in (0, 1)]  # -0.0199, -0.0247
    assert f"seed 0 {per_seed[0]:+.4f}, seed 1 {per_seed[1]:+.4f}" in full and "| 2 x 6 (30) |" in full
    assert " ± " in full  # both configurations' mean ± seed standard deviation
    assert full.endswith("| cannot be decided |")  # two seeds: the seed component has 1 df
    gcpa = next(line for line in text.splitlines() if line.startswith("| gcpa-only | night | 60 m | abs_rel |"))
    assert "(base seeds 1 unpaired)" in gcpa
    assert gcpa.endswith("| **worse (one seed: training noise is not in the interval)** |")
    assert not any(line.startswith("| base-s1 ") or line.startswith("| full-s1 ") for line in text.splitlines())


def test_report_baseline_labels_old_per_image_csvs_from_the_frames_table_or_says_why_not(monkeypatch, tmp_path):
    import pandas as pd
    import pytest
    import typer

    tables = {rev: _per_image(e, s, clusters=False) for rev, e, s in
              (("b0", 0.0, 0), ("b1", 0.0, 1), ("f0", -0.02, 0), ("f1", -0.02, 1), ("g0", 0.03, 0))}
    with pytest.raises(typer.Exit):  # no cluster column and no frames table: a clear error, not a verdict
        _baseline_section(monkeypatch, tables)
    frames = tmp_path / "robotcar"
    frames.mkdir()
    pose = [1.0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    rows = [{"frame_id": str(1000 + i), "dataset": "robotcar", "split": "test", "role": "target", "sequence": "run",
             "condition": "night", "timestamp_us": 1_000_000 * i, "T_world_cam": pose[:3] + [25.0 * i] + pose[4:]}
            for i in range(30)]
    pd.DataFrame(rows).to_parquet(frames / "frames.parquet")
    text = _baseline_section(monkeypatch, tables, str(tmp_path / "{dataset}"))
    full = next(line for line in text.splitlines() if line.startswith("| full | night | 60 m | abs_rel |"))
    assert "| 2 x 8 (30) |" in full  # 25 m steps, 100 m stretches: 4 frames each -> 8 stretches


def test_seed_groups_gather_name_s_seed_runs_and_refuse_mixed_configurations():
    import pytest

    from pipeline.evaluation.experiments import configuration_of, seed_groups

    assert configuration_of("t3-full-s12") == "t3-full" and configuration_of("b-t3-with-sd") == "b-t3-with-sd"
    rows = [{"name": "a", "params": {"train": {"seed": 0}, "m": 1}},
            {"name": "a-s1", "params": {"train": {"seed": 1}, "m": 1}}]
    assert [r["name"] for r in seed_groups(rows)["a"]] == ["a", "a-s1"]
    with pytest.raises(ValueError, match="differs from a in more than train.seed: m"):
        seed_groups(rows[:1] + [{"name": "a-s1", "params": {"train": {"seed": 1}, "m": 2}}])
    with pytest.raises(ValueError, match="repeat a train.seed"):
        seed_groups(rows[:1] + [{"name": "a-s1", "params": {"train": {"seed": 0}, "m": 1}}])


# --- the evaluation report (reports/<dataset>.md): this run apart from the paper, counts, links, labels ----------

def _condition_block(abs_rel: float, frames: int, caps: tuple[str, ...]) -> dict:
    from pipeline.evaluation.metrics import METRIC_NAMES

    block = {cap: {m: abs_rel if m == "abs_rel" else 0.5 for m in METRIC_NAMES} for cap in caps}
    return block | {"counts": {"frames": frames, "no_gt": 0, **{cap: {"images": frames, "pixels": 100 * frames,
                                                                      "ratio_median": 1.0, "ratio_std": 0.1}
                                                                for cap in caps}}}


def _result(dataset: str, frames: dict[str, int], model_dataset: str | None = None):
    from pipeline.evaluation.evaluate import EvaluationResult

    caps = (40.0, 60.0) if dataset == "robotcar" else (80.0,)
    keys = tuple(f"{int(c)}m" for c in caps)
    meta = {"kind": "promptmono", "path": "model.pt", "dataset": model_dataset or dataset, "size": [192, 96],
            "backbone": "ResNet18", "train_data": "translated", "steps": 40, "pose_source": "gt", "profile": "demo",
            "prompt_module": "gcpa"}
    return EvaluationResult(
        dataset=dataset, protocol="robotcar_adds" if dataset == "robotcar" else "nuscenes_md4all", scaling="median",
        caps=caps, conditions=tuple(frames), metrics={c: _condition_block(0.2468, n, keys) for c, n in frames.items()},
        baselines={"flat": {c: _condition_block(0.5791, n, keys) for c, n in frames.items()}}, bins=[],
        per_image=[], samples=[], model=meta)


def _sections(text: str) -> tuple[str, str]:
    this_run, paper = text.split("\n## Paper, real data", 1)
    assert "## This run" in this_run
    return this_run, paper


def test_the_report_keeps_the_papers_rows_in_their_own_tables_after_this_runs():
    from pipeline.evaluation.report import render_markdown

    text = render_markdown(_result("robotcar", {"day": 3, "night": 2}), "robotcar", _result(
        "robotcar", {"day": 3}).model, "frames/robotcar")
    this_run, paper = _sections(text)
    assert "0.247" in this_run and "0.579" in this_run  # this run's model and baseline rows
    assert "| ADDS |" not in this_run and "0.105" not in this_run  # no published row among them
    assert "0.247" not in paper and "PromptMono (GCPA)" not in paper and "flat depth" not in paper
    assert "| ADDS |" in paper and "0.105" in paper and "Table 3: Full model" in paper and "real data" in text
    assert "paper (real RobotCar)" in text and "ours (this run, frames/robotcar)" in text


def test_each_condition_of_the_report_says_its_own_test_frame_count():
    from pipeline.evaluation.report import render_markdown

    result = _result("robotcar", {"day": 3, "night": 2})
    this_run, _ = _sections(render_markdown(result, "robotcar", result.model, "frames/robotcar"))
    assert "### Day: 3 test frames" in this_run and "### Night: 2 test frames" in this_run
    assert "5 test frames" not in this_run and "test frames per condition: Day 3, Night 2" in this_run
    nuscenes = _result("nuscenes", {"day-clear": 4, "night": 1, "day-rain": 4})
    this_run, _ = _sections(render_markdown(nuscenes, "nuscenes", nuscenes.model, "frames/nuscenes"))
    assert "Day-clear 4, Night 1, Day-rain 4" in this_run


def test_a_model_is_labelled_with_the_training_data_of_the_dataset_it_was_trained_on():
    from pipeline.evaluation.report import render_markdown, train_data_label

    robotcar_model = _result("nuscenes", {"day-clear": 4, "night": 4, "day-rain": 4}, model_dataset="robotcar")
    this_run, _ = _sections(render_markdown(robotcar_model, "nuscenes", robotcar_model.model, "frames/nuscenes"))
    assert "192x96 dT(n)" in this_run and "dT(nr)" not in this_run
    assert train_data_label({"dataset": "nuscenes", "train_data": "translated", "size": [576, 320]},
                            "robotcar") == ("M*", "dT(nr)")
    assert train_data_label({"train_data": "translated", "size": [512, 256]}, "robotcar") == ("M", "dT(n)")


def test_the_written_report_links_its_picture_and_its_distance_csv(tmp_path):
    from pipeline.evaluation.report import write_report

    result = _result("robotcar", {"day": 3, "night": 3})
    md, png, csv = tmp_path / "reports" / "rc.md", tmp_path / "reports" / "rc_q.png", tmp_path / "plots" / "rc.csv"
    md.parent.mkdir()
    csv.parent.mkdir()
    write_report(result, "robotcar", result.model, md, png, csv, data_label="frames/robotcar")
    text = md.read_text()
    assert "](rc_q.png)" in text and "](../plots/rc.csv)" in text
    assert png.is_file() and csv.is_file()
