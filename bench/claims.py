"""Tables 1 and 3 at bench scale and the paper's claims decided by the project's verdict rule.

    .venv/bin/python bench/claims.py                       # the b-* experiments (reports/bench_claims.md)
    .venv/bin/python bench/claims.py --role full=my-full --role baseline=my-base --out /tmp/claims.md
    .venv/bin/python bench/claims.py --role nuscenes:full=ns-full-rerun      # one dataset's row only
    .venv/bin/python bench/claims.py --role full=b-t3-full,b-t3-full-s1,b-t3-full-s2   # three seeds of a row
    .venv/bin/python bench/claims.py --export reports/bench_claims_runs    # + copy every run into the repo
    .venv/bin/python bench/claims.py --from reports/bench_claims_runs      # rebuild from those copies alone

Each role of :data:`pipeline.evaluation.claims.ROLES` names one or more experiments (``--role
ROLE=EXP[,EXP...]``; defaults: the ``b-*`` names of ``experiments/table3.sh``). Every name also takes
the experiments named ``<name>-s<seed>`` (``dvc exp run --queue -n b-t3-full-s1 -S train.seed=1 ...``): the
runs of one row are its seeds, read from each run's ``train.seed``; the runs of a row must differ in nothing
else. The runs come from this repository's DVC experiments (their ``refs/exps`` commits, read with git) or,
with ``--from FOLDER``, from copies that ``--export FOLDER`` wrote (``bench/claims_runs.py``). For each
dataset a row keeps the runs whose ``metrics/<dataset>.json`` that run really produced (its model block
matches its params; an experiment run with targets of the other dataset only carries the workspace's
metrics and is left out). It writes

* one table per dataset: every row's abs_rel and a1 per condition at the primary cap (one seed: the value
  and evaluate's image-level bootstrap interval; several: the mean ± standard deviation over seeds), the
  trivial baselines, the depth net's parameters, and the CPU cost (train and evaluate wall seconds);
* the claims at a glance: one table line per comparison (difference, interval, verdict, every seed's own
  difference), and the prompt module's selection per condition over a row's seeds (:func:`prompt_summary`);
* the paper's claims (:func:`pipeline.evaluation.claims.paper_claims`), each decided by
  :mod:`pipeline.evaluation.verdict` over seeds x clusters of test images, with each seed's own difference and
  each row's mean ± seed standard deviation beside it;
* the shared stages' cost (render, extract, CycleGAN, translate, pairs) and the test sets (frames per
  condition, metres of street the RobotCar test frames span, nuScenes test scenes);
* the exact ``dvc exp run`` command of every run, rebuilt from its params against this checkout's
  params.yaml.

Also writes the figures as JSON beside the markdown (``--json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.claims_runs import ExperimentRuns, FolderRuns, cluster_params_of, export_run  # noqa: E402
from pipeline.config.loader import load_params  # noqa: E402
from pipeline.evaluation.claims import (  # noqa: E402
    ROLES,
    UNKNOWN_SEED,
    Claim,
    ClaimResult,
    Comparison,
    ComparisonResult,
    evaluate_claims,
    paper_claims,
)
from pipeline.evaluation.clusters import cluster_plural, cluster_unit  # noqa: E402
from pipeline.evaluation.experiments import (  # noqa: E402
    SEED_PARAM,
    check_seed_runs,
    dotted_get,
    flat_params,
    seeded_table,
)
from pipeline.evaluation.verdict import MIN_CLUSTERS, Estimate, describe  # noqa: E402
from pipeline.models.summary import parameter_summary  # noqa: E402

#: rows beyond the paper's (RobotCar): L_sd with the easy pass updating BatchNorm's running statistics (the former
#: behaviour), the baseline without the pretrained encoder, and the paper's regime (learned poses, self-teacher)
EXTRA_ROLES = ("with_sd_bn_update", "baseline_scratch", "baseline_learned", "full_learned")
ALL_ROLES = ROLES + EXTRA_ROLES
#: dataset -> role -> experiment (experiments/table3.sh names them; every name also takes its -s<seed> runs)
DEFAULT_ROLES = {
    "robotcar": {"md2_day": "b-t1-md2-day", "md2_cyclegan": "b-t1-md2-cyclegan", "baseline": "b-t3-baseline",
                 "with_sd": "b-t3-with-sd", "with_gcpa": "b-t3-with-gcpa", "full": "b-t3-full",
                 "with_sd_bn_update": "b-t3-with-sd-bn-update", "baseline_scratch": "b-t3-baseline-scratch",
                 "baseline_learned": "b-t3-baseline-learned", "full_learned": "b-t3-full-learned"},
    "nuscenes": {"baseline": "b-ns-baseline", "with_sd": "b-ns-with-sd", "with_gcpa": "b-ns-with-gcpa",
                 "full": "b-ns-full"},
}
LABELS = {"md2_day": "Monodepth2, day only (Table 1)",
          "md2_cyclegan": "Monodepth2 + CycleGAN: the day model on night images translated to day (Table 1)",
          "baseline": "Baseline: day + translated images (Table 3)",
          "with_sd": "w/ L_sd (Table 3)", "with_gcpa": "w/ GCPA (Table 3)", "full": "Full (Tables 1, 3)",
          "with_sd_bn_update": "w/ L_sd, easy pass updating BatchNorm statistics (former behaviour)",
          "baseline_scratch": "Baseline from scratch (no pretrained encoder)",
          "baseline_learned": "Baseline, learned poses (the paper's regime)",
          "full_learned": "Full, learned poses, self-teacher (the paper's regime)"}
#: stage targets of the rows queued for one dataset only (shown in their command lines)
DEFAULT_TARGETS = {
    "robotcar": {r: "train@robotcar evaluate@robotcar" for r in ALL_ROLES},
    "nuscenes": {r: "train@nuscenes evaluate@nuscenes" for r in ("baseline", "with_sd", "with_gcpa", "full")},
}
DATASETS = {"robotcar": {"day": "day", "cap": 60}, "nuscenes": {"day": "day-clear", "cap": 80}}


# ---------------------------------------------------------------------------------------------- rows and runs


def runs_of_names(names: list[str], available: list[str]) -> list[str]:
    """The experiments a role's names stand for: each name itself (when it exists) and every ``<name>-s<seed>``,
    in seed order, without repeats."""
    out: list[str] = []
    for name in names:
        seeds = sorted((int(m[1]), n) for n in available if (m := re.fullmatch(re.escape(name) + r"-s([0-9]+)", n)))
        for n in ([name] if name in available else []) + [n for _, n in seeds]:
            if n not in out:
                out.append(n)
    return out


def scored_by(row: dict, dataset: str) -> bool:
    """Whether the experiment's ``metrics/<dataset>.json`` came from its own model (not the workspace's)."""
    metrics = row["metrics"].get(f"metrics/{dataset}.json") or {}
    model = metrics.get("model") or {}
    params = row["params"]
    train = row["metrics"].get(f"metrics/train/{dataset}.json") or {}
    return bool(model) and model.get("profile") == dotted_get(params, "train.profile") and \
        model.get("train_data") == dotted_get(params, "train.data") and \
        train.get("profile") == dotted_get(params, "train.profile") and \
        (model.get("prompt_module") or "none") == _prompt_module(params)


def _prompt_module(params: dict) -> str:
    if not dotted_get(params, "model.gcpa"):
        return "none"
    return str(dotted_get(params, "model.prompt"))


def run_seed(row: dict) -> Any:
    """The run's train.seed (claims.UNKNOWN_SEED for params without one)."""
    seed = dotted_get(row["params"], SEED_PARAM)
    return UNKNOWN_SEED if seed is None else seed


def command_line(name: str, params: dict, base: dict, targets: str) -> str:
    """``dvc exp run -n NAME -S k=v ...`` for the params where this experiment differs from ``base``."""
    a, b = flat_params(params), flat_params(base)
    sets = []
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key) and key in a:
            value = a[key]
            text = json.dumps(value) if isinstance(value, (list, dict)) else ("null" if value is None else
                                                                             str(value).lower() if isinstance(
                                                                                 value, bool) else str(value))
            sets.append(f"-S {key}={text}")
    return " ".join(["dvc exp run -n", name, *sets, *([targets] if targets else [])])


def mean_depth_label(block: dict, dataset: str) -> str:
    """Row label of the mean-depth baseline, from how its metrics say it was estimated."""
    estimate = block.get("estimate")
    if not estimate:  # metrics of an evaluation before the baseline left whole clusters out
        return "trivial: leave-one-image-out per-pixel mean GT depth"
    return f"trivial: mean GT depth of other {cluster_plural(dataset)}, {estimate['cell_px']}-px cells"


def shared_cost(row: dict, dataset: str) -> dict[str, float]:
    m = row["metrics"]
    cost = {"synth (both datasets)": dotted_get(m.get("metrics/synth_timing.json") or {}, "stage_seconds"),
            f"extract {dataset}": dotted_get(m.get(f"metrics/extract/{dataset}.json") or {}, "stage_seconds")}
    for path, tree in sorted(m.items()):
        for kind in ("gan", "translate"):
            if path.startswith(f"metrics/{kind}/{dataset}-"):
                cost[f"{kind} {path.split('/')[-1][:-5]}"] = (tree or {}).get("stage_seconds")
    cost[f"pairs {dataset}"] = dotted_get(m.get(f"metrics/pairs/{dataset}.json") or {}, "stage_seconds")
    return {k: float(v) for k, v in cost.items() if v is not None}


def parameters(params: dict, base_cfg) -> int:
    model = dataclasses.replace(base_cfg.model, gcpa=bool(dotted_get(params, "model.gcpa")),
                                prompt=str(dotted_get(params, "model.prompt")),
                                cgpb=bool(dotted_get(params, "model.cgpb")),
                                encoder_layers=int(dotted_get(params, "model.encoder_layers")))
    return int(parameter_summary(model, base_cfg.pose)["depth_net"])


# ---------------------------------------------------------------------------------------------- the table


def _mean(values: list) -> float | None:
    values = [float(v) for v in values if v is not None]
    return float(np.mean(values)) if values else None


def value_cell(metrics: list[dict], cond: str, cap: str, metric: str) -> str:
    """One run: ``value [image-level bootstrap interval]``; several: ``mean ± seed sd (n seeds)``."""
    values = [v for v in (dotted_get(m, f"{cond}.{cap}.{metric}") for m in metrics) if v is not None]
    if not values:
        return ""
    if len(metrics) == 1:
        ci = dotted_get(metrics[0], f"{cond}.ci.{cap}.{metric}")
        return f"{values[0]:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else f"{values[0]:.3f}"
    sd = float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")
    return f"{np.mean(values):.3f} ± {sd:.3f} ({len(values)} seeds)"


def row_summary(role: str, runs: list[dict], dataset: str, conditions: list[str], cap: str, cfg, base_params: dict,
                targets: str) -> dict:
    """The JSON of one row: its runs (seed, metrics, interval, seconds, command) and means over them."""
    out_runs = []
    for run in runs:
        m = run["metrics"][f"metrics/{dataset}.json"]
        train = run["metrics"].get(f"metrics/train/{dataset}.json") or {}
        out_runs.append({
            "experiment": run["name"], "rev": run["rev"], "seed": run_seed(run), "train_seconds": train.get("seconds"),
            "train_stage_seconds": train.get("stage_seconds"), "steps": train.get("steps") or 0,
            "evaluate_stage_seconds": m.get("stage_seconds"),
            "metrics": {c: {k: dotted_get(m, f"{c}.{cap}.{k}") for k in ("abs_rel", "a1")} for c in conditions},
            "intervals": {c: {k: dotted_get(m, f"{c}.ci.{cap}.{k}") for k in ("abs_rel", "a1")} for c in conditions},
            "command": command_line(run["name"], run["params"], base_params, targets)})
    values = {c: {k: [r["metrics"][c][k] for r in out_runs if r["metrics"][c][k] is not None]
                  for k in ("abs_rel", "a1")} for c in conditions}
    return {
        "role": role, "experiments": [r["experiment"] for r in out_runs], "seeds": [r["seed"] for r in out_runs],
        "parameters": parameters(runs[0]["params"], cfg),
        "train_seconds": _mean([r["train_seconds"] for r in out_runs]), "steps": out_runs[0]["steps"],
        "evaluate_stage_seconds": _mean([r["evaluate_stage_seconds"] for r in out_runs]),
        "metrics": {c: {k: {"mean": float(np.mean(v)) if v else None,
                            "seed_sd": float(np.std(v, ddof=1)) if len(v) > 1 else None}
                        for k, v in ks.items()} for c, ks in values.items()},
        "runs": out_runs,
    }


def table_lines(present: dict[str, list[dict]], summaries: dict[str, dict], dataset: str, conditions: list[str],
                cap: str, metrics0: dict, confidence: float) -> list[str]:
    head = ["row", "experiments (seeds)", *(f"{c} {m}" for c in conditions for m in ("abs_rel", "a1")),
            "depth-net params", "train s (s/step)", "evaluate s"]
    lines = [f"abs_rel and a1 at {cap} ({metrics0.get('scaling', '')} scaling). A row of one run: its value "
             f"[{100 * confidence:g} % image-level bootstrap interval of evaluate: it treats every test image as "
             "independent and leaves training noise out, so it is optimistic]; a row of several seeds: mean ± "
             "standard deviation over its seeds. Times: wall seconds on this machine's 2 CPU cores (mean over "
             "the runs).", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for role, runs in present.items():
        s = summaries[role]
        metrics = [r["metrics"][f"metrics/{dataset}.json"] for r in runs]
        secs, steps = s["train_seconds"], s["steps"]
        per_step = f" ({secs / steps:.2f})" if secs and steps else ""
        names = ", ".join(f"`{r['name']}` ({run_seed(r)})" for r in runs)
        vals = [LABELS[role], names, *(value_cell(metrics, c, cap, k) for c in conditions for k in ("abs_rel", "a1")),
                f"{s['parameters'] / 1e6:.3f} M", f"{secs:.0f}{per_step}" if secs is not None else "",
                f"{s['evaluate_stage_seconds'] or 0:.0f}"]
        lines.append("| " + " | ".join(vals) + " |")
    for base in ("flat", "mean_depth"):
        b = dotted_get(metrics0, f"baselines.{base}")
        if b:
            label = "trivial: flat map" if base == "flat" else mean_depth_label(b, dataset)
            lines.append("| " + " | ".join([label, "", *(value_cell([b], c, cap, k) for c in conditions
                                                         for k in ("abs_rel", "a1")), "", "", ""]) + " |")
    return lines


# ---------------------------------------------------------------------------------------------- the claims


def _interval(e: Estimate) -> str:
    return f"{e.mean:+.4f} [{e.low:+.4f}, {e.high:+.4f}]"


def comparison_text(c: ComparisonResult, confidence: float, several: bool) -> str:
    """One comparison: the deciding difference and its interval, every seed's own difference, the two rows'
    means ± seed sd, the secondary metrics, and the verdict (at the corrected level too in a claim of several)."""
    parts = [f"{c.comparison.describe()}: {c.metric} {describe(c.estimate, confidence)}", f"per seed: {c.per_seed()}",
             f"{c.rows[0].describe()} vs {c.rows[1].describe()}"]
    if c.left_out:
        parts.append("not paired: " + "; ".join(f"{n} seeds {', '.join(map(str, s))}" for n, s in c.left_out.items()))
    parts += [f"{m} {_interval(e)}" for m, e in c.secondary.items()]
    against = f" (at {100 * c.against_confidence:.3g} %: {c.against})" if several else ""
    return "; ".join(parts) + f" -> {c.label}{against}"


def claim_lines(results: list[ClaimResult], confidence: float) -> list[str]:
    lines = []
    for r in results:
        if not r.results:
            lines.append(f"- {r.claim.text}: **{r.verdict}** (needs {', '.join(r.missing)})")
            continue
        several = len(r.results) > 1
        evidence = " | ".join(comparison_text(c, confidence, several) for c in r.results)
        lines.append(f"- {r.claim.text}: **{r.label}**. {evidence}")
    return lines


def _finite(x: float) -> float | None:
    """JSON has no inf or nan: None for what could not be estimated (one seed's seed variance, ...)."""
    return float(x) if np.isfinite(x) else None


def _estimate_json(e: Estimate) -> dict:
    return {"difference": e.mean, "interval": [_finite(e.low), _finite(e.high)], "se": _finite(e.se), "df": e.df,
            "seeds": e.seeds, "clusters": e.clusters, "seed_variance": _finite(e.seed_variance),
            "cluster_variance": _finite(e.cluster_variance), "per_seed": list(e.per_seed),
            "training_noise_included": e.training_noise_included}


def claim_json(r: ClaimResult) -> dict:
    return {"key": r.claim.key, "text": r.claim.text, "verdict": r.verdict, "label": r.label,
            "missing": list(r.missing),
            "comparisons": [{"comparison": c.comparison.describe(), "metric": c.metric, **_estimate_json(c.estimate),
                             "verdict": c.verdict, "label": c.label, "seeds_paired": list(c.seeds),
                             "against_confidence": c.against_confidence, "verdict_at_against_confidence": c.against,
                             "rows": {row.label: {"per_seed": list(row.per_seed), "mean": row.mean,
                                                  "seed_sd": None if np.isnan(row.seed_sd) else row.seed_sd}
                                      for row in c.rows},
                             "seeds_not_paired": {n: list(s) for n, s in c.left_out.items()},
                             "secondary": {m: _estimate_json(e) for m, e in c.secondary.items()}}
                            for c in r.results]}


def diagnostic_claims(conditions: list[str]) -> list[Claim]:
    """Comparisons of the rows in :data:`EXTRA_ROLES` with the Table 3 rows they vary, per condition; each reads
    as "x is better than y" like the paper's claims."""
    claims = []
    for cond in conditions:
        claims += [
            Claim(f"bn_untouched_helps_{cond}",
                  f"L_sd with BatchNorm untouched by the easy pass beats L_sd with it updated at {cond} (how much "
                  "of L_sd's effect was the running statistics)",
                  (Comparison("with_sd", cond, y="with_sd_bn_update"),)),
            Claim(f"pretrained_encoder_helps_{cond}",
                  f"The shared pretrained encoder helps the baseline at {cond}",
                  (Comparison("baseline", cond, y="baseline_scratch"),)),
            Claim(f"dataset_poses_help_{cond}",
                  f"The baseline with the dataset's poses beats the baseline with learned poses at {cond}",
                  (Comparison("baseline", cond, y="baseline_learned"),)),
            Claim(f"full_beats_baseline_learned_{cond}",
                  f"In the paper's regime (learned poses, self-teacher) Full beats the baseline at {cond}",
                  (Comparison("full_learned", cond, y="baseline_learned"),)),
        ]
    return claims


def design_sensitivity(results: list[ClaimResult], confidence: float, power: float = 0.8) -> list[dict]:
    """For every paired comparison of two trained rows that was run: the interval's half-width (a difference
    smaller than it cannot be decided by this design) and the smallest true difference the design decides with
    probability ``power`` under the rule's own t interval: ``(t_{1-a/2, df} + t_{power, df}) * se``, from the
    comparison's own se and df (seed and cluster components as estimated)."""
    out, seen = [], set()
    for r in results:
        for c in r.results:
            e = c.estimate
            key = (c.comparison.describe(), c.metric)
            if not c.comparison.paired or key in seen or not np.isfinite(e.se) or not np.isfinite(e.df):
                continue
            seen.add(key)
            t_level = float(stats.t.ppf(0.5 + confidence / 2, e.df))
            t_power = float(stats.t.ppf(power, e.df))
            out.append({"comparison": c.comparison.describe(), "metric": c.metric, "seeds": e.seeds,
                        "clusters": e.clusters, "difference": e.mean, "se": e.se, "df": e.df,
                        "half_width": t_level * e.se, "power": power,
                        "smallest_decided_difference": (t_level + t_power) * e.se,
                        "seed_share_of_variance": (_finite(e.seed_variance / e.se ** 2)
                                                   if e.seeds > 1 and e.se > 0 else None)})
    return out


def sensitivity_lines(rows: list[dict], confidence: float) -> list[str]:
    lines = [f"Per paired comparison (abs_rel): the {100 * confidence:g} % interval's half-width (a smaller "
             "difference cannot be decided), the smallest true difference decided with probability "
             f"{100 * rows[0]['power']:g} % (from its own standard error and degrees of freedom), and the share of "
             "the variance that comes from training seeds (empty with one seed, whose interval leaves it out).", "",
             "| comparison | seeds | clusters | difference | half-width | smallest decided (80 %) | seed share |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        share = f"{100 * r['seed_share_of_variance']:.0f} %" if r["seed_share_of_variance"] is not None else ""
        lines.append(f"| {r['comparison']} | {r['seeds']} | {r['clusters']} | {r['difference']:+.4f} | "
                     f"{r['half_width']:.4f} | {r['smallest_decided_difference']:.4f} | {share} |")
    return lines


def claims_intro(dataset: str, cap: str, clusters: dict[str, int], cfg, confidence: float) -> list[str]:
    unit = cluster_unit(dataset, cfg.eval.cluster_stretch_m, cfg.eval.cluster_fallback_frames)
    counts = ", ".join(f"{c} {n}" for c, n in clusters.items())
    return [f"### {dataset}: the paper's claims in full", "",
            f"Decided from abs_rel at {cap} by `pipeline/evaluation/verdict.py`: for every seed and every cluster of "
            f"test images ({cluster_plural(dataset)}; a cluster: a {unit}; per condition: {counts}) the mean "
            "per-image difference (paired on the same images; unpaired for one row's challenging vs day images); "
            f"the {100 * confidence:g} % t interval of their mean adds a seed component (rows paired by train.seed) "
            "and a cluster component. **holds** / **does not hold** when it excludes 0 on the claimed / other side, "
            f"**cannot be decided** otherwise and always below {MIN_CLUSTERS} clusters per condition. A claim of "
            "several comparisons holds when each holds, and does not hold when one goes the other way at the "
            "Bonferroni-corrected level (shown as `at ... %`). With one seed per row the interval holds test-set "
            "noise only (`one seed`). Beside each difference: each seed's own difference and each row's mean "
            "± standard deviation over seeds (means weigh every cluster equally, as the estimate does). a1's "
            "difference is evidence only (`pipeline/evaluation/claims.py`).", ""]


# ---------------------------------------------------------------------------------------------- one dataset


#: what the at-a-glance tables show (the rule itself is described under the claims in full)
GLANCE_INTRO = ("Each of the paper's claims as decided by the project's verdict rule (the next sections give the rule "
                "and every figure behind each line). A difference is the first row's abs_rel minus the second's "
                "(\"x better than y\": negative where x is better), or, for one row on two image sets, the first "
                "set's minus the second's; \"per seed\" is each training seed's own difference.")


def glance_lines(results: list[ClaimResult], confidence: float) -> list[str]:
    """Every claim that ran, one line per comparison: the claim and its verdict (on its first comparison), the
    comparison, its difference and interval, that comparison's own verdict, seeds x clusters and each seed's
    difference; the claims that did not run on one line after the table."""
    head = ["claim", "verdict", "comparison", f"abs_rel difference [{100 * confidence:g} %]", "this comparison",
            "seeds x clusters", "per seed"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        for i, c in enumerate(r.results):
            e = c.estimate
            cells = [r.claim.text if i == 0 else "", f"**{r.label}**" if i == 0 else "", c.comparison.describe(),
                     _interval(e), c.label, f"{e.seeds} x {e.clusters}",
                     ", ".join(f"{d:+.3f}" for d in e.per_seed)]
            lines.append("| " + " | ".join(cells) + " |")
    not_run = [r for r in results if not r.results]
    if not_run:
        lines += ["", "Not run: " + "; ".join(f"{r.claim.text} (needs {', '.join(r.missing)})" for r in not_run)
                  + "."]
    return lines


def _prompt_block(run: dict, dataset: str) -> dict | None:
    block = run["metrics"][f"metrics/{dataset}.json"].get("prompt")
    return block if block and block.get("module") not in (None, "none") else None


def prompt_summary(present: dict[str, list[dict]], dataset: str) -> dict[str, dict]:
    """Role -> the prompt module's figures per condition over its runs (evaluate's ``prompt`` block,
    pipeline/evaluation/prompt_eval.py): means over seeds of entropy, top weight and the prompt path's variation
    against the feature's, the learned scale's range, and per non-reference condition the mix distance to the
    reference condition with its permutation null and how many seeds exceed it."""
    out = {}
    for role, runs in present.items():
        blocks = [b for r in runs if (b := _prompt_block(r, dataset))]
        if not blocks:
            continue
        first = blocks[0]
        conditions = {}
        for cond in first["conditions"]:
            per = [b["conditions"][cond] for b in blocks if cond in b["conditions"]]
            entry = {k: _mean([p.get(k) for p in per]) for k in ("entropy", "top_weight", "path_std_to_feature_std")}
            mixes = [b["mix_distance"][cond] for b in blocks if cond in b.get("mix_distance", {})]
            if mixes:
                entry["mix_distance"] = {
                    "total_variation": _mean([m["total_variation"] for m in mixes]),
                    "null_high": _mean([m["null_high"] for m in mixes]),
                    "seeds_above_null": sum(m["total_variation"] > m["null_high"] for m in mixes),
                    "seeds": len(mixes)}
            conditions[cond] = entry
        out[role] = {"module": first["module"], "prompts": first.get("prompts"), "runs": len(blocks),
                     "entropy_max": first.get("entropy_max"), "reference": first.get("reference"),
                     "scale_min": min(b["scale"]["min"] for b in blocks),
                     "scale_max": max(b["scale"]["max"] for b in blocks), "conditions": conditions}
    return out


def prompt_lines(summary: dict[str, dict], confidence: float) -> list[str]:
    """The prompt module's table: how far its selection is from uniform and whether it differs by condition."""
    lines = ["How the prompt module selects its prompts on the test images (evaluate's `prompt` figures, "
             "pipeline/evaluation/prompt_eval.py; means over a row's seeds): the selection's entropy (uniform = the "
             "maximum), the top prompt's weight (uniform = 1/N), the learned scale of the logits over heads and "
             "seeds (initialised at 1), the prompt path's variation across images against the feature's, and the "
             "total variation between the condition's mean mix and the reference condition's beside the "
             f"permutation null's {100 * confidence:g} % quantile (what it reaches when the conditions share one "
             "mix), with the seeds whose distance exceeds it.", "",
             "| row | condition | entropy (max) | top weight (1/N) | scale range | path sd / feature sd "
             f"| mix distance to the reference | null {100 * confidence:g} % | seeds above |",
             "|---|---|---|---|---|---|---|---|---|"]
    for role, s in summary.items():
        n, emax = s["prompts"], s["entropy_max"]
        for i, (cond, e) in enumerate(s["conditions"].items()):
            m = e.get("mix_distance")
            mix = [f"{m['total_variation']:.4f}", f"{m['null_high']:.4f}", f"{m['seeds_above_null']} of {m['seeds']}"] \
                if m else ["(reference)" if cond == s["reference"] else "", "", ""]
            cells = [LABELS[role] if i == 0 else "", cond,
                     f"{e['entropy']:.4f} ({emax:.4f})" if e["entropy"] is not None else "",
                     f"{e['top_weight']:.3f} ({1 / n:.3f})" if e["top_weight"] is not None and n else "",
                     f"{s['scale_min']:.4f}-{s['scale_max']:.4f}" if i == 0 else "",
                     f"{e['path_std_to_feature_std']:.3f}" if e["path_std_to_feature_std"] is not None else "", *mix]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def dataset_section(source, dataset: str, rows: dict[str, list[dict]], base_params: dict, cfg,
                    targets: dict[str, str], confidence: float) -> tuple[list[str], dict]:
    spec = DATASETS[dataset]
    cap = f"{spec['cap']}m"
    present = {role: [r for r in rows[role] if scored_by(r, dataset)] for role in ALL_ROLES if role in rows}
    skipped = sorted(r["name"] for role in rows for r in rows[role] if not scored_by(r, dataset))
    present = {role: runs for role, runs in present.items() if runs}
    out: dict = {"dataset": dataset, "cap_m": spec["cap"], "rows": {}, "skipped": skipped}
    lines = [f"## {dataset}", ""]
    if not present:
        return lines + ["No experiment of this benchmark scored this dataset.", ""], out
    first = (present.get("full") or next(iter(present.values())))[0]
    metrics0 = first["metrics"][f"metrics/{dataset}.json"]
    conditions = [c for c in metrics0 if isinstance(metrics0[c], dict) and cap in metrics0[c]]
    conditions = [spec["day"]] + [c for c in conditions if c != spec["day"]] if spec["day"] in conditions \
        else conditions
    ts = source.test_set(first, dataset)
    out["test_set"] = ts
    if ts:
        lines += [test_set_line(ts, conditions), ""]
    out["rows"] = {role: row_summary(role, runs, dataset, conditions, cap, cfg, base_params, targets.get(role, ""))
                   for role, runs in present.items()}
    lines += table_lines(present, out["rows"], dataset, conditions, cap, metrics0, confidence)
    if skipped:
        lines += ["", f"Not scored on {dataset} (run with the other dataset's targets only): "
                  + ", ".join(f"`{n}`" for n in skipped) + "."]
    tables = role_tables(source, present, dataset)
    clusters = clusters_per_condition(next(iter(tables.values()))) if tables else {}
    out["clusters"] = clusters
    challenging = [c for c in conditions if c != spec["day"]]
    results = evaluate_claims(paper_claims(challenging, spec["day"], roles=tuple(tables)), tables, spec["cap"],
                              confidence=confidence)
    lines += ["", f"### {dataset}: the claims at a glance", "", GLANCE_INTRO, ""] + glance_lines(results, confidence)
    prompts = prompt_summary(present, dataset)
    if prompts:
        lines += ["", f"### {dataset}: the prompt module's selection", ""] + prompt_lines(prompts, confidence)
        out["prompt"] = prompts
    lines += [""] + claims_intro(dataset, cap, clusters, cfg, confidence) + claim_lines(results, confidence)
    out["claims"] = [claim_json(r) for r in results]
    diagnostics = [c for c in evaluate_claims(diagnostic_claims([spec["day"], *challenging]), tables, spec["cap"],
                                              confidence=confidence) if c.results]
    if diagnostics:
        lines += ["", f"### {dataset}: beyond the paper's claims", "",
                  "The same rule on the rows the paper has no counterpart of: what the former BatchNorm behaviour of "
                  "L_sd's easy pass did, what the shared pretrained encoder gives, and the paper's own regime "
                  "(learned poses, the depth net as its own teacher).", ""] + glance_lines(diagnostics, confidence)
        lines += [""] + claim_lines(diagnostics, confidence)
        out["diagnostics"] = [claim_json(r) for r in diagnostics]
    sensitivity = design_sensitivity(results, confidence)
    if sensitivity:
        lines += ["", f"### {dataset}: what this design can decide", ""] + sensitivity_lines(sensitivity, confidence)
        out["sensitivity"] = sensitivity
    cost = shared_cost(first, dataset)
    out["shared_cost_seconds"] = cost
    if cost:
        lines += ["", "Shared stages (run once, cached for every row): "
                  + ", ".join(f"{k} {v:.0f} s" for k, v in cost.items()) + "."]
    return lines + [""], out


def test_set_line(ts: dict, conditions: list[str]) -> str:
    parts = []
    for c in conditions:
        e = ts.get(c) or ts.get("day-clear" if c == "day" else c) or {}
        if e:
            extra = f", {e['span_m'] / 1000:.2f} km of street" if "span_m" in e else f", {e['sequences']} scenes"
            parts.append(f"{c}: {e['frames']} frames{extra}")
    return (f"Test set: {'; '.join(parts)}. Training targets per condition: "
            f"{', '.join(f'{k} {v}' for k, v in ts['train_targets'].items())}.")


def role_tables(source, present: dict[str, list[dict]], dataset: str) -> dict[str, pd.DataFrame]:
    """Role -> the per-image tables of its runs with a ``seed`` column (roles without any table are left out)."""
    tables = {}
    for role, runs in present.items():
        per_seed = {run_seed(r): t for r in runs if (t := source.per_image(r, dataset)) is not None}
        if per_seed:
            tables[role] = seeded_table(per_seed)
    return tables


def clusters_per_condition(table: pd.DataFrame) -> dict[str, int]:
    first_seed = table[table["seed"] == table["seed"].iloc[0]]
    return {str(c): int(g["cluster"].nunique()) for c, g in first_seed.groupby("condition")}


# ---------------------------------------------------------------------------------------------- the report


def cost_claim(sections: dict, cfg) -> list[str]:
    """GCPA's parameters (exact counts) and time (the rows' seconds per step, mean over their runs)."""
    base_model = dataclasses.replace(cfg.model, gcpa=False)
    with_model = dataclasses.replace(cfg.model, gcpa=True, prompt="gcpa", cgpb=True)
    n0 = parameter_summary(base_model, cfg.pose)["depth_net"]
    s1 = parameter_summary(with_model, cfg.pose)
    added = s1["depth_net"] - n0
    breakdown = s1["prompt_breakdown"]
    without = added - breakdown.get("prompts", 0) - breakdown.get("cgpb", 0)
    lines = [f"- GCPA costs ~0.8 M parameters: **does not hold as built** ({added / 1e6:.3f} M added to the depth net "
             f"at N={cfg.model.num_prompts}, C=256; {without / 1e6:.3f} M without the CGPB and the prompt tensor, "
             "which is most likely what the paper counted: docs/reference/model.md §5). Exact counts, no interval "
             "needed."]
    ratios = []
    for ds, sec in sections.items():
        rows = sec.get("rows", {})
        for a, b in (("with_gcpa", "baseline"), ("full", "with_sd")):
            if a in rows and b in rows and rows[a]["steps"] and rows[b]["steps"] and rows[a]["train_seconds"] \
                    and rows[b]["train_seconds"]:
                ra = rows[a]["train_seconds"] / rows[a]["steps"]
                rb = rows[b]["train_seconds"] / rows[b]["steps"]
                ratios.append(f"{ds} {a}/{b} {ra / rb:.2f}x ({ra:.2f} vs {rb:.2f} s/step)")
    if ratios:
        lines.append("- GCPA costs little time: training seconds per step, mean over a row's runs, timed as the queue "
                     "ran (not isolated: whatever else ran on the machine is in them): "
                     + "; ".join(ratios) + ". Queue timings carry no interval and compare nothing across machines "
                     "or days: `bench/train_step_time.py` is the repeated measurement (goal: <= 1.10x).")
    measured = step_time_line(STEP_TIME_RESULTS)
    if measured:
        lines.append(measured)
    return lines


#: the committed result of bench/train_step_time.py (the repeated, isolated step timing)
STEP_TIME_RESULTS = ROOT / "bench" / "results" / "train_step_time.json"


def step_time_line(path: Path) -> str | None:
    """GCPA's step time over the baseline's from ``bench/train_step_time.py``'s JSON, per input size, with the
    load average the run recorded before it (None without the file)."""
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    ratios = [f"{r['ratio_to_baseline']:.3f}x at {r['size'][0]}x{r['size'][1]} (median of {doc.get('repeats', '?')} "
              f"steps: {r['median_s']:.3f} s)" for r in doc.get("results", []) if r.get("variant") == "gcpa"]
    if not ratios:
        return None
    load = doc.get("load_before")
    load_text = f"; load average before the run {min(load):.1f}-{max(load):.1f}" if load else ""
    shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    return (f"- GCPA's step time over the baseline's, `bench/train_step_time.py` (`{shown}`, "
            f"batch {doc.get('batch')}, {doc.get('threads')} threads{load_text}): " + "; ".join(ratios) + ".")


def header(runs: dict[str, dict], rows: dict[str, dict[str, list[dict]]]) -> list[str]:
    """What the rows share: world, training budget, pose regime, scaling, seeds (read from their params)."""
    def values(key):
        return sorted({str(dotted_get(r["params"], key)) for r in runs.values()})

    profile = values("train.profile")
    steps = sorted({(dotted_get(r["params"], f"train.profiles.{p}.epochs") or 0) *
                    (dotted_get(r["params"], f"train.profiles.{p}.steps_per_epoch") or 0)
                    for r in runs.values() for p in [dotted_get(r["params"], "train.profile")]})
    per_row = sorted({len(rs) for ds in rows.values() for rs in ds.values() if rs})
    poses = values("pose.source")
    pose_text = {"gt": "the dataset's poses (`pose.source=gt`: RobotCar VO as extracted, nuScenes ego poses), "
                       "not the learned pose net", "learned": "the learned pose net (`pose.source=learned`)"}
    return ["# Bench claims: Tables 1 and 3 at bench scale, decided over seeds and clusters of test images", "",
            "Generated by `bench/claims.py`; rerun it to rebuild this file (the discussion at the end is "
            "`reports/bench_claims_notes.md`).", "",
            f"- World: synthetic profile {', '.join(values('synth.profile'))} (params.yaml `synth.profiles`), RobotCar "
            f"test stride {', '.join(values('extract.robotcar.test_stride'))}.",
            f"- Training: profile {', '.join(profile)} ({', '.join(str(s) for s in steps)} steps); encoder start "
            f"`model.init` {', '.join(values('model.init'))} (pretrained: the dataset's one shared encoder, "
            "Monodepth2 on day images for pretrain.steps_factor x a row's steps, docs/pretraining.md, standing in for "
            "the paper's ImageNet weights; scratch: random); runs per row: "
            f"{', '.join(map(str, per_row))}; train.seed {', '.join(values(SEED_PARAM))}.",
            "- Poses: " + "; ".join(pose_text.get(p, p) for p in poses) + (
                ". Labelled as such: the learned regime learns day depth on RobotCar but its night depth is worse than "
                "with dataset poses (reports/bench_selfsup.md), which would confound every night claim."
                if poses == ["gt"] else "."),
            "- Table 1's \"Monodepth2 + CycleGAN\" (paper §4.3) is the day-trained Monodepth2 scoring night test "
            "images translated to day by the CycleGAN's G_B (`eval.test_time_translation=true`, stage "
            "`gan_translate_test`; its training is the day row's, restored from the run cache or retrained "
            "identically). RobotCar only: Table 1 is RobotCar's.",
            f"- Scoring: {', '.join(values('eval.scaling'))} scaling.", ""]


def parse_roles(items: list[str], ap: argparse.ArgumentParser) -> dict[str, dict[str, list[str]]]:
    """dataset -> role -> experiment names, from the defaults and ``--role [DATASET:]ROLE=EXP[,EXP...]``."""
    roles = {ds: {r: [n] for r, n in DEFAULT_ROLES[ds].items()} for ds in DATASETS}
    for item in items:
        spec, _, names = item.partition("=")
        dataset, _, role = spec.rpartition(":")
        listed = [n for n in names.split(",") if n]
        if role not in ALL_ROLES or not listed or (dataset and dataset not in DATASETS):
            ap.error(f"--role {item!r}: expected [DATASET:]ROLE=EXPERIMENT[,EXPERIMENT...] with ROLE one of "
                     f"{ALL_ROLES} "
                     f"and DATASET one of {tuple(DATASETS)}")
        for ds in ([dataset] if dataset else DATASETS):
            roles[ds][role] = listed
    return roles


def load_rows(source, roles: dict[str, dict[str, list[str]]]) -> tuple[dict, dict, list[str]]:
    """(experiment -> run, dataset -> role -> runs, the names found nowhere); a role's runs checked to differ in
    their train.seed only."""
    available = source.names()
    loaded: dict[str, dict] = {}
    rows: dict[str, dict[str, list[dict]]] = {}
    missing = []
    for ds, by_role in roles.items():
        rows[ds] = {}
        for role, names in by_role.items():
            found = runs_of_names(names, available)
            missing += [f"{role}={n}" for n in names if not any(f == n or f.startswith(n + "-s") for f in found)]
            for name in found:
                loaded.setdefault(name, source.row(name))
            rows[ds][role] = [loaded[n] for n in found]
            try:
                if found:
                    check_seed_runs(f"the {role} row", rows[ds][role])
            except ValueError as e:
                raise ValueError(f"{e}; name the row's runs explicitly: --role {ds}:{role}=EXP,EXP,...") from e
    return loaded, rows, sorted(set(missing))


def _shown_path(path: Path | None) -> str | None:
    """``path`` relative to the repository when it lies inside it (no machine's absolute path in a report)."""
    if path is None:
        return None
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return str(path)


def commands(sections: dict) -> list[str]:
    out, seen = [], set()
    for sec in sections.values():
        for role in ALL_ROLES:
            for run in (sec.get("rows", {}).get(role) or {}).get("runs", []):
                if run["experiment"] not in seen:
                    seen.add(run["experiment"])
                    out.append(run["command"])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--role", action="append", default=[], metavar="[DATASET:]ROLE=EXP[,EXP...]",
                    help=f"experiments of a role ({', '.join(ALL_ROLES)}), for both datasets or one "
                         "(nuscenes:full=EXP); "
                         f"each name also takes its NAME-s<seed> runs; defaults: {DEFAULT_ROLES}")
    ap.add_argument("--from", dest="from_folder", type=Path, default=None,
                    help="read the runs from this folder (written by --export) instead of the experiment refs")
    ap.add_argument("--export", type=Path, default=None,
                    help="also copy every run read (params, metrics, per-image CSVs with clusters, test sets) here")
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench_claims.md")
    ap.add_argument("--notes", type=Path, default=ROOT / "reports" / "bench_claims_notes.md",
                    help="hand-written discussion appended to the report when the file exists")
    ap.add_argument("--json", type=Path, default=ROOT / "reports" / "bench_claims.json")
    ap.add_argument("--targets", action="append", default=[], metavar="[DATASET:]ROLE=TARGETS",
                    help="stage targets a row was queued with (shown in its command line), e.g. "
                         f"'robotcar:md2_day=train@robotcar evaluate@robotcar'; defaults: {DEFAULT_TARGETS}")
    args = ap.parse_args()
    roles = parse_roles(args.role, ap)
    targets = {ds: dict(DEFAULT_TARGETS[ds]) for ds in DATASETS}
    for item in args.targets:
        spec, _, t = item.partition("=")
        dataset, _, role = spec.rpartition(":")
        for ds in ([dataset] if dataset else DATASETS):
            targets[ds][role] = t
    cfg = load_params(args.params)
    base_params = yaml.safe_load(args.params.read_text())
    default_clusters = (cfg.eval.cluster_stretch_m, cfg.eval.cluster_fallback_frames)
    try:
        source = FolderRuns(args.from_folder) if args.from_folder else \
            ExperimentRuns(lambda params: cluster_params_of(params, default_clusters))
        loaded, rows, missing = load_rows(source, roles)
        if args.export:
            for run in loaded.values():
                export_run(source, run, [ds for ds in DATASETS if scored_by(run, ds)], args.export)
        confidence = cfg.eval.confidence
        lines, sections = header(loaded, rows), {}
        for dataset in DATASETS:
            part, data = dataset_section(source, dataset, rows[dataset], base_params, cfg, targets[dataset],
                                         confidence)
            lines += part
            sections[dataset] = data
    except (ValueError, FileNotFoundError) as e:
        sys.exit(f"error: {e}")
    lines += ["## Cost of GCPA", ""] + cost_claim(sections, cfg) + [""]
    lines += ["## Commands", "", "Each run (the params where it differs from this checkout's params.yaml; "
              "`experiments/table3.sh` runs them one after another, or queue them with `--queue` and run "
              "`dvc exp run --run-all --jobs 1`):", "", "```", *commands(sections), "```", ""]
    if missing:
        lines += [f"Experiments not found: {', '.join(missing)}.", ""]
    if args.notes.is_file():
        lines += [args.notes.read_text().rstrip(), ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    args.json.write_text(json.dumps({"roles": roles, "source": _shown_path(args.from_folder) or "refs/exps",
                                     "confidence": confidence, "datasets": sections}, indent=2, default=float) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out} and {args.json}")


if __name__ == "__main__":
    main()
