"""Claims decided by the one verdict rule (pipeline/evaluation/claims.py): hand-computed paired and unpaired
estimates from known per-image tables, the multi-comparison semantics, too few clusters, the one-seed label, and
pairing by seed."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pipeline.evaluation.claims import (
    DOES_NOT_HOLD,
    HOLDS,
    UNDECIDED,
    Claim,
    Comparison,
    compare_one,
    evaluate_claims,
    paper_claims,
    runs_of,
)


def _table(values_by_condition: dict[str, np.ndarray], seed=None, per_cluster: int = 2) -> pd.DataFrame:
    """Per-image rows; image ``i`` of a condition is in cluster ``<condition>/<i // per_cluster>``; a1 = 0.8 -
    abs_rel, so a1 differences mirror abs_rel's."""
    rows = []
    for cond, values in values_by_condition.items():
        for i, v in enumerate(values):
            rows.append({"frame_id": f"{cond}-{i}", "condition": cond, "cap_m": 60, "abs_rel": float(v),
                         "a1": float(0.8 - v), "cluster": f"{cond}/{i // per_cluster}"})
    table = pd.DataFrame(rows)
    return table if seed is None else table.assign(seed=seed)


def _spread(cluster_means, sizes) -> np.ndarray:
    """Per-image values with the given cluster means: each cluster's images are mean -+ 0.004 alternately (and the
    mean itself for an odd last one), so the cluster mean is exact but images differ."""
    out = []
    for m, n in zip(cluster_means, sizes):
        offsets = [0.004 * (1 if k % 2 == 0 else -1) for k in range(n - n % 2)] + [0.0] * (n % 2)
        out += [m + o for o in offsets]
    return np.array(out)


def _t_interval(mean, parts, confidence=0.95):
    """The verdict's interval written out: parts = [(variance, df)], df = Satterthwaite bounded by the smallest
    df of a part with >= 10 % of the variance."""
    var = sum(v for v, _ in parts)
    df = var**2 / sum(v * v / d for v, d in parts)
    df = min([df] + [d for v, d in parts if v >= 0.1 * var])
    half = stats.t.ppf(0.5 + confidence / 2, df) * np.sqrt(var)
    return mean - half, mean + half, df


SIZES = [3, 2, 2, 2, 2]  # cluster 0 has one image more: clusters, not images, weigh equally
BASE = np.linspace(0.20, 0.30, sum(SIZES))


def test_paired_one_seed_hand_computed_holds_with_the_one_seed_label():
    diff = _spread([-0.01, -0.02, -0.03, -0.02, -0.02], SIZES)  # cluster means: mean -0.02, deviations +-0.01
    tables = {"base": _table({"night": BASE}, per_cluster=1), "full": _table({"night": BASE + diff}, per_cluster=1)}
    labels = {f"night-{i}": c for i, c in enumerate(np.repeat(np.arange(5), SIZES))}
    r = compare_one(Comparison("full", "night", y="base"), tables, 60, "abs_rel", ("a1",), 0.95, clusters=labels)
    se = np.sqrt((0.01**2 + 0.01**2) / 4 / 5)  # cluster means' variance (n - 1) over 5 clusters
    assert r.estimate.mean == pytest.approx(-0.02) and r.estimate.se == pytest.approx(se)
    assert r.estimate.df == 4 and r.estimate.clusters == 5 and r.estimate.seeds == 1
    half = stats.t.ppf(0.975, 4) * se  # 2.776 * 0.00316 = 0.00878
    assert (r.estimate.low, r.estimate.high) == pytest.approx((-0.02 - half, -0.02 + half))
    assert r.verdict == HOLDS and r.label == "holds (one seed: training noise is not in the interval)"
    assert r.secondary["a1"].mean == pytest.approx(0.02)  # a1 = 0.8 - abs_rel: evidence, the mirror image
    assert r.per_seed() == "seed unknown -0.0200"


def test_paired_two_seeds_hand_computed_is_undecided_although_both_seeds_agree():
    seed_diffs = {0: [-0.01, -0.02, -0.03, -0.02, -0.02], 1: [-0.03, -0.04, -0.05, -0.04, -0.04]}
    base = pd.concat([_table({"night": BASE + 0.01 * s}, seed=s, per_cluster=1) for s in (0, 1)])
    full = pd.concat([_table({"night": BASE + 0.01 * s + _spread(d, SIZES)}, seed=s, per_cluster=1)
                      for s, d in seed_diffs.items()])
    labels = {f"night-{i}": c for i, c in enumerate(np.repeat(np.arange(5), SIZES))}
    r = compare_one(Comparison("full", "night", y="base"), {"base": base, "full": full}, 60, "abs_rel", (), 0.95,
                    clusters=labels)
    assert r.estimate.per_seed == pytest.approx((-0.02, -0.04)) and r.estimate.mean == pytest.approx(-0.03)
    v_seed = np.var([-0.02, -0.04], ddof=1) / 2  # 1e-4
    v_cluster = np.var([-0.02, -0.03, -0.04, -0.03, -0.03], ddof=1) / 5  # 1e-5
    low, high, df = _t_interval(-0.03, [(v_seed, 1), (v_cluster, 4)])
    assert df == 1  # the seed component (1 df) holds > 10 % of the variance
    assert (r.estimate.low, r.estimate.high, r.estimate.df) == pytest.approx((low, high, df))
    assert r.verdict == UNDECIDED and r.label == UNDECIDED  # two seeds cannot pin a seed variance down
    assert r.per_seed() == "seed 0 -0.0200, seed 1 -0.0400"
    # each row's mean over clusters (equal weights) per seed, and its seed standard deviation
    base_cluster_means = pd.Series(BASE).groupby(np.repeat(np.arange(5), SIZES)).mean().mean()
    assert r.rows[1].per_seed == pytest.approx((base_cluster_means, base_cluster_means + 0.01))
    assert r.rows[0].mean - r.rows[1].mean == pytest.approx(r.estimate.mean)
    assert r.rows[1].seed_sd == pytest.approx(0.01 / np.sqrt(2))
    assert r.rows[0].describe().startswith("full (night) ") and " ± " in r.rows[0].describe()


def test_unpaired_hand_computed_day_trained_model_worse_at_night():
    day = _spread([0.10, 0.12, 0.11, 0.13, 0.09], SIZES)
    night = _spread([0.30, 0.34, 0.32, 0.31, 0.33], [2, 2, 2, 2, 2])
    table = _table({"day": day, "night": night}, per_cluster=1)
    table["cluster"] = [f"day/{c}" for c in np.repeat(np.arange(5), SIZES)] + [f"night/{i // 2}" for i in range(10)]
    r = compare_one(Comparison("md2_day", "night", than="day"), {"md2_day": table}, 60, "abs_rel", (), 0.95)
    mean = np.mean([0.30, 0.34, 0.32, 0.31, 0.33]) - np.mean([0.10, 0.12, 0.11, 0.13, 0.09])  # 0.21
    parts = [(np.var([0.30, 0.34, 0.32, 0.31, 0.33], ddof=1) / 5, 4), (np.var([0.10, 0.12, 0.11, 0.13, 0.09],
                                                                               ddof=1) / 5, 4)]
    low, high, df = _t_interval(mean, parts)
    assert r.estimate.mean == pytest.approx(0.21) and df == 4
    assert (r.estimate.low, r.estimate.high) == pytest.approx((low, high))
    assert r.verdict == HOLDS and r.label == "holds (one seed: training noise is not in the interval)"
    r = compare_one(Comparison("md2_day", "day", than="night"), {"md2_day": table}, 60, "abs_rel", (), 0.95)
    assert r.verdict == DOES_NOT_HOLD


def test_fewer_than_five_clusters_cannot_be_decided_however_clear_the_difference():
    base = np.linspace(0.2, 0.3, 40)
    tables = {"base": _table({"night": base}, per_cluster=10), "full": _table({"night": base - 0.05}, per_cluster=10)}
    r = compare_one(Comparison("full", "night", y="base"), tables, 60, "abs_rel", (), 0.95)
    assert r.estimate.clusters == 4 and r.estimate.mean == pytest.approx(-0.05)
    assert r.verdict == UNDECIDED
    assert r.label == "cannot be decided (4 clusters < 5; one seed: training noise is not in the interval)"
    claim = Claim("k", "Full helps", (Comparison("full", "night", y="base"),))
    (result,) = evaluate_claims([claim], tables, 60)
    assert result.verdict == UNDECIDED
    assert result.label == "cannot be decided (4 clusters < 5; one seed: training noise is not in the interval)"


def _claim_tables(full_diffs: dict[str, list[float]]) -> dict[str, pd.DataFrame]:
    """Rows full, baseline, with_sd, with_gcpa on 5 clusters of 2 images: ``full - row`` has the given cluster
    means."""
    base = np.linspace(0.2, 0.3, 10)
    tables = {r: _table({"night": base - _spread(d, [2] * 5)}) for r, d in full_diffs.items()}
    return tables | {"full": _table({"night": base})}


def _ratio_diffs(t_ratio: float) -> list[float]:
    """5 cluster means with mean / se = t_ratio (se = 0.01 / sqrt(10))."""
    mean = t_ratio * 0.01 / np.sqrt(10)
    return [mean + 0.01, mean - 0.01, mean, mean, mean]


def test_a_claim_of_several_comparisons_holds_only_when_each_holds_and_fails_only_at_the_corrected_level():
    """`Full is best` = full better than each of 3 rows. With 4 df, t(0.975) = 2.78 and the Bonferroni level
    1 - 0.05 / 3 needs t(0.9917) = 3.96: a comparison 3.3 se the wrong way is not enough to say 'does not hold'."""
    def claim_verdict(ratios):
        diffs = dict(zip(("baseline", "with_sd", "with_gcpa"), (_ratio_diffs(t) for t in ratios)))
        tables = _claim_tables(diffs)
        claim = Claim("full_best", "Full is best", tuple(Comparison("full", "night", y=r) for r in diffs))
        (result,) = evaluate_claims([claim], tables, 60)
        return result

    holds = claim_verdict([-5, -5, -5])
    assert holds.verdict == HOLDS and holds.label == "holds (one seed: training noise is not in the interval)"
    one_undecided = claim_verdict([-5, -5, -1])
    assert one_undecided.verdict == UNDECIDED
    weak_against = claim_verdict([-5, -5, 3.3])  # decided the other way at 95 %, not at 98.3 %
    assert [r.verdict for r in weak_against.results] == [HOLDS, HOLDS, DOES_NOT_HOLD]
    assert [r.against for r in weak_against.results] == [HOLDS, HOLDS, UNDECIDED]
    assert weak_against.results[0].against_confidence == pytest.approx(1 - 0.05 / 3)
    assert weak_against.verdict == UNDECIDED
    strong_against = claim_verdict([-5, -5, 5])
    assert strong_against.verdict == DOES_NOT_HOLD
    assert strong_against.label == "does not hold (one seed: training noise is not in the interval)"


def test_a_single_comparison_is_decided_at_the_claims_confidence():
    tables = _claim_tables({r: _ratio_diffs(3.3) for r in ("baseline", "with_sd", "with_gcpa")})
    claim = Claim("k", "Full helps", (Comparison("full", "night", y="baseline"),))
    (result,) = evaluate_claims([claim], tables, 60)
    assert result.verdict == DOES_NOT_HOLD and result.results[0].against_confidence == pytest.approx(0.95)


def test_rows_are_paired_by_seed_label_and_unshared_seeds_are_named():
    base = np.linspace(0.2, 0.3, 10)
    # seed s shifts both rows by s / 100 (shared data order); full's own gain is -0.01 * (1 + s)
    x = {s: _table({"night": base + s / 100 - 0.01 * (1 + s)}) for s in (0, 1, 2)}
    y = pd.concat([_table({"night": base + s / 100}, seed=s) for s in (1, 2, 3)])
    r = compare_one(Comparison("full", "night", y="base"), {"full": x, "base": y}, 60, "abs_rel", (), 0.95)
    assert r.seeds == (1, 2) and r.estimate.per_seed == pytest.approx((-0.02, -0.03))
    assert r.left_out == {"full": (0,), "base": (3,)}
    assert r.per_seed() == "seed 1 -0.0200, seed 2 -0.0300"
    assert list(runs_of(y)) == [1, 2, 3] and list(runs_of({10: x[0], 2: x[1]})) == [2, 10]
    with pytest.raises(ValueError, match="share no seed"):
        compare_one(Comparison("full", "night", y="base"), {"full": {0: x[0]}, "base": y}, 60, "abs_rel", (), 0.95)


def test_paired_comparison_refuses_different_images_and_missing_clusters():
    a = _table({"night": np.full(10, 0.2)})
    b = _table({"night": np.full(11, 0.2)})
    with pytest.raises(ValueError, match="different night images"):
        compare_one(Comparison("a", "night", y="b"), {"a": a, "b": b}, 60, "abs_rel", (), 0.95)
    with pytest.raises(ValueError, match="no `cluster` column"):
        compare_one(Comparison("a", "night", y="b"), {"a": a.drop(columns="cluster"), "b": a}, 60, "abs_rel", (), 0.95)
    with pytest.raises(ValueError, match="no cluster label"):
        compare_one(Comparison("a", "night", y="b"), {"a": a, "b": a}, 60, "abs_rel", (), 0.95,
                    clusters={"night-0": 0})
    other = a.assign(cluster="elsewhere")
    with pytest.raises(ValueError, match="in cluster"):
        compare_one(Comparison("a", "night", y="b"), {"a": a, "b": other}, 60, "abs_rel", (), 0.95)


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
    wobble = np.tile([0.002, -0.002], 15)  # images of a cluster differ; the offsets below are per row
    tables = {r: _table({"day": base, "night": base + off + (wobble if r != "baseline" else 0)}, per_cluster=3)
              for r, off in (("baseline", 0.0), ("with_sd", -0.01), ("with_gcpa", -0.01), ("full", -0.03))}
    results = {r.claim.key: r for r in evaluate_claims(claims, tables, 60)}
    assert results["day_trained_loses_night"].verdict == "not run"
    assert results["day_trained_loses_night"].missing == ("md2_day",)
    assert results["sd_helps_night"].verdict == HOLDS
    assert results["full_best_night"].verdict == HOLDS
    tables["full"] = _table({"day": base, "night": base - 0.005 + wobble}, per_cluster=3)  # loses to with_sd
    results = {r.claim.key: r for r in evaluate_claims(claims, tables, 60)}
    assert results["full_best_night"].verdict == DOES_NOT_HOLD


def test_claim_text_and_keys_are_unique():
    claims = paper_claims(["night", "rain"], "day-clear")
    assert len({c.key for c in claims}) == len(claims)
    assert all(isinstance(c, Claim) and c.comparisons for c in claims)


def test_test_time_translation_row_has_its_own_claims_and_stays_out_of_full_best():
    claims = paper_claims(["night"], "day")
    full = next(c for c in claims if c.key == "full_best_night")
    assert "md2_cyclegan" not in [c.y for c in full.comparisons]
    base = np.linspace(0.2, 0.3, 30)
    wobble = np.tile([0.002, -0.001, -0.001], 10)
    tables = {r: _table({"day": base, "night": base + off + wobble * k}, per_cluster=3) for k, (r, off) in
              enumerate((("md2_day", 0.2), ("md2_cyclegan", 0.1), ("full", 0.15)))}
    results = {r.claim.key: r for r in evaluate_claims(claims, tables, 60)}
    assert results["test_time_translation_helps_night"].verdict == HOLDS
    assert results["full_beats_test_time_translation_night"].verdict == DOES_NOT_HOLD  # 0.15 worse than 0.10
    assert results["sd_helps_night"].verdict == "not run"


# --- bench/claims.py: rows of several seeds, read from a folder of runs --------------------------------------

def _bench_run(folder, name: str, seed: int, sd_weight: float, effect: float) -> None:
    import json

    import yaml

    d = folder / name
    (d / "metrics" / "train").mkdir(parents=True)
    params = {"synth": {"profile": "bench"}, "extract": {"robotcar": {"test_stride": 10}},
              "train": {"seed": seed, "profile": "bench", "data": "translated",
                        "profiles": {"bench": {"epochs": 1, "steps_per_epoch": 10}}},
              "model": {"gcpa": False, "prompt": "gcpa", "cgpb": True, "encoder_layers": 18},
              "loss": {"sd_weight": sd_weight}, "pose": {"source": "gt"}, "eval": {"scaling": "median"}}
    (d / "params.yaml").write_text(yaml.safe_dump(params))
    base = np.linspace(0.2, 0.3, 30) + seed / 100
    wobble = np.repeat(np.random.default_rng(seed).normal(0, 0.002, 6), 5)
    day, night = base, base + 0.05 + effect + (wobble if effect else 0)
    table = pd.concat([_table({"day": day, "night": night}, per_cluster=5)])
    table.to_csv(d / "robotcar_per_image.csv", index=False)
    metrics = {"model": {"profile": "bench", "train_data": "translated", "prompt_module": "none"},
               "scaling": "median", "day": {"60m": {"abs_rel": day.mean(), "a1": 0.8 - day.mean()}},
               "night": {"60m": {"abs_rel": night.mean(), "a1": 0.8 - night.mean()}}}
    (d / "metrics" / "robotcar.json").write_text(json.dumps(metrics))
    (d / "metrics" / "train" / "robotcar.json").write_text(json.dumps({"profile": "bench", "steps": 10,
                                                                       "seconds": 5.0}))
    (d / "robotcar_test_set.json").write_text(json.dumps({"train_targets": {"day": 10}, "day": {"frames": 30,
                                                          "sequences": 1, "span_m": 600.0}}))


def _claims_report(runs, out, monkeypatch):
    """Run bench/claims.py on the folder of runs ``runs``, writing c.md and c.json into ``out``."""
    import sys
    from pathlib import Path

    import bench.claims as bench

    out.mkdir()
    monkeypatch.setattr(sys, "argv", ["claims.py", "--from", str(runs), "--out", str(out / "c.md"), "--json",
                                      str(out / "c.json"), "--notes", str(out / "none.md"), "--params",
                                      str(Path(__file__).resolve().parents[1] / "params.yaml")])
    bench.main()
    return out


def test_bench_claims_rebuilds_from_a_folder_with_seeded_rows(tmp_path, monkeypatch):
    import json
    import sys
    from pathlib import Path

    import bench.claims as bench

    monkeypatch.setattr(bench, "parameter_summary", lambda model, pose: {"depth_net": 100, "prompt_breakdown": {}})
    runs = tmp_path / "runs"
    for name, seed, sd, effect in (("b-t3-baseline", 0, 0, 0.0), ("b-t3-baseline-s1", 1, 0, 0.0),
                                   ("b-t3-with-sd", 0, 4, -0.02), ("b-t3-with-sd-s1", 1, 4, -0.03),
                                   ("unrelated-s1", 1, 0, 0.0)):
        _bench_run(runs, name, seed, sd, effect)
    params = Path(__file__).resolve().parents[1] / "params.yaml"

    def run(folder, out):
        monkeypatch.setattr(sys, "argv", ["claims.py", "--from", str(folder), "--out", str(out / "c.md"), "--json",
                                          str(out / "c.json"), "--notes", str(out / "none.md"), "--params",
                                          str(params), "--export", str(out / "copy")])
        out.mkdir()
        bench.main()
        return (out / "c.md").read_text(), json.loads((out / "c.json").read_text())

    text, doc = run(runs, tmp_path / "a")
    rows = doc["datasets"]["robotcar"]["rows"]
    assert rows["with_sd"]["experiments"] == ["b-t3-with-sd", "b-t3-with-sd-s1"] and rows["with_sd"]["seeds"] == [0, 1]
    sd = next(c for c in doc["datasets"]["robotcar"]["claims"] if c["key"] == "sd_helps_night")
    (comparison,) = sd["comparisons"]
    assert comparison["seeds_paired"] == [0, 1] and len(comparison["per_seed"]) == 2
    assert comparison["seeds"] == 2 and comparison["clusters"] == 6
    line = next(x for x in text.splitlines() if x.startswith("- L_sd helps at night"))
    assert "per seed: seed 0 " in line and ", seed 1 " in line and " ± " in line
    assert "(2 seeds)" in text  # the table's mean ± seed sd cells
    assert "unrelated" not in text
    again, _ = run(tmp_path / "a" / "copy", tmp_path / "b")  # the exported copy rebuilds the same report
    assert again == text.replace(str(runs), str(tmp_path / "a" / "copy"))


def test_a_role_takes_its_name_s_seed_runs():
    from bench.claims import runs_of_names

    available = ["full", "full-s2", "full-s10", "full-sd", "fuller-s1", "base-s0"]
    assert runs_of_names(["full"], available) == ["full", "full-s2", "full-s10"]
    assert runs_of_names(["base", "full-s2"], available) == ["base-s0", "full-s2"]


def test_bench_claims_reports_the_rows_beyond_the_paper_and_what_the_design_can_decide(tmp_path, monkeypatch):
    import json

    import bench.claims as bench

    monkeypatch.setattr(bench, "parameter_summary", lambda model, pose: {"depth_net": 100, "prompt_breakdown": {}})
    runs = tmp_path / "runs"
    for name, seed, sd, effect in (("b-t3-baseline", 0, 0, 0.0), ("b-t3-baseline-s1", 1, 0, 0.0),
                                   ("b-t3-baseline-s2", 2, 0, 0.0),
                                   ("b-t3-with-sd", 0, 4, -0.02), ("b-t3-with-sd-s1", 1, 4, -0.03),
                                   ("b-t3-with-sd-s2", 2, 4, -0.025),
                                   ("b-t3-with-sd-bn-update", 0, 4, 0.01), ("b-t3-with-sd-bn-update-s1", 1, 4, 0.02),
                                   ("b-t3-with-sd-bn-update-s2", 2, 4, 0.015)):
        _bench_run(runs, name, seed, sd, effect)
    out = _claims_report(runs, tmp_path / "out", monkeypatch)
    doc = json.loads((out / "c.json").read_text())["datasets"]["robotcar"]
    assert set(doc["rows"]) == {"baseline", "with_sd", "with_sd_bn_update"}
    (bn,) = [c for c in doc["diagnostics"] if c["key"] == "bn_untouched_helps_night"]
    (comparison,) = bn["comparisons"]
    # with_sd - with_sd_bn_update at night: the effects above, -0.02 - 0.01, -0.03 - 0.02, -0.025 - 0.015 (+ wobble)
    assert comparison["seeds_paired"] == [0, 1, 2] and comparison["difference"] == pytest.approx(-0.04, abs=0.004)
    assert bn["verdict"] == "holds"
    # only the rows that were run: no pretrained-encoder or learned-pose comparison
    assert not [c for c in doc["diagnostics"] if "learned" in c["key"] or "pretrained" in c["key"]]
    sens = {r["comparison"]: r for r in doc["sensitivity"]}
    row = next(r for k, r in sens.items() if "with_sd" in k and "baseline" in k and "night" in k)
    claim = next(c for c in doc["claims"] if c["key"] == "sd_helps_night")["comparisons"][0]
    low, high = claim["interval"]
    assert row["half_width"] == pytest.approx((high - low) / 2, rel=1e-9)
    assert row["smallest_decided_difference"] > row["half_width"] and row["seeds"] == 3
    assert 0 <= row["seed_share_of_variance"] <= 1
    assert "what this design can decide" in (out / "c.md").read_text()


def _prompt_block(entropy: float, top: float, scale: tuple[float, float], night_tv: float, null: float) -> dict:
    cond = {"entropy": entropy, "top_weight": top, "path_std_to_feature_std": 0.1}
    return {"module": "gcpa", "prompts": 5, "entropy_max": float(np.log(5)), "reference": "day",
            "scale": {"min": scale[0], "max": scale[1], "mean": sum(scale) / 2},
            "conditions": {"day": cond, "night": dict(cond, path_std_to_feature_std=0.3)},
            "mix_distance": {"night": {"total_variation": night_tv, "null_high": null, "ci": [0, 1], "p_value": 0.5}}}


def test_bench_claims_tabulates_each_claim_and_the_prompt_selection_over_seeds(tmp_path, monkeypatch):
    import json

    import bench.claims as bench

    monkeypatch.setattr(bench, "parameter_summary", lambda model, pose: {"depth_net": 100, "prompt_breakdown": {}})
    runs = tmp_path / "runs"
    for name, seed, sd, effect in (("b-t3-baseline", 0, 0, 0.0), ("b-t3-baseline-s1", 1, 0, 0.0),
                                   ("b-t3-with-gcpa", 0, 0, -0.02), ("b-t3-with-gcpa-s1", 1, 0, -0.03)):
        _bench_run(runs, name, seed, sd, effect)
    # the GCPA rows' prompt figures: seed 0's night mix is beyond its null, seed 1's is not
    for name, block in (("b-t3-with-gcpa", _prompt_block(1.60, 0.22, (0.99, 1.01), 0.006, 0.004)),
                        ("b-t3-with-gcpa-s1", _prompt_block(1.50, 0.30, (0.98, 1.00), 0.002, 0.004))):
        path = runs / name / "metrics" / "robotcar.json"
        metrics = json.loads(path.read_text())
        params = runs / name / "params.yaml"
        params.write_text(params.read_text().replace("gcpa: false", "gcpa: true"))
        metrics["prompt"], metrics["model"]["prompt_module"] = block, "gcpa"
        path.write_text(json.dumps(metrics))
    out = _claims_report(runs, tmp_path / "out", monkeypatch)
    text = (out / "c.md").read_text()
    doc = json.loads((out / "c.json").read_text())["datasets"]["robotcar"]
    # at a glance: one line for the GCPA claim with its interval and both seeds' own differences
    claim = next(c for c in doc["claims"] if c["key"] == "gcpa_helps_night")["comparisons"][0]
    (line,) = [x for x in text.splitlines() if x.startswith("| GCPA helps at night |")]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2] == "with_gcpa better than baseline (night)"
    assert cells[3] == f"{claim['difference']:+.4f} [{claim['interval'][0]:+.4f}, {claim['interval'][1]:+.4f}]"
    assert cells[5] == "2 x 6" and cells[6] == ", ".join(f"{d:+.3f}" for d in claim["per_seed"])
    assert "Not run: " in text and "needs md2_day" in text
    # the prompt table: means over the two seeds, the scale's range over both, one seed of two above its null
    prompt = doc["prompt"]["with_gcpa"]
    assert prompt["runs"] == 2 and (prompt["scale_min"], prompt["scale_max"]) == (0.98, 1.01)
    night = prompt["conditions"]["night"]
    assert night["entropy"] == pytest.approx(1.55) and night["top_weight"] == pytest.approx(0.26)
    assert night["path_std_to_feature_std"] == pytest.approx(0.3)
    assert night["mix_distance"] == pytest.approx({"total_variation": 0.004, "null_high": 0.004,
                                                   "seeds_above_null": 1, "seeds": 2})
    assert "baseline" not in doc["prompt"]  # a row without a prompt module has no prompt figures
    (row,) = [x for x in text.splitlines() if x.startswith("|  | night | 1.5500")]
    assert "| 0.0040 | 0.0040 | 1 of 2 |" in row


def test_the_gcpa_step_time_line_reads_the_isolated_benchmark_and_its_load(tmp_path):
    import json

    import bench.claims as bench

    path = tmp_path / "train_step_time.json"
    path.write_text(json.dumps({
        "batch": 8, "threads": 2, "repeats": 5, "load_before": [0.2, 0.05, 0.1],
        "results": [{"variant": "baseline", "size": [192, 96], "median_s": 1.0, "ratio_to_baseline": 1.0},
                    {"variant": "gcpa", "size": [192, 96], "median_s": 1.25, "ratio_to_baseline": 1.25}]}))
    line = bench.step_time_line(path)
    assert "1.250x at 192x96 (median of 5 steps: 1.250 s)" in line and "load average before the run 0.1-0.2" in line
    assert "1.000x" not in line  # GCPA's ratio only
    assert bench.step_time_line(tmp_path / "absent.json") is None
