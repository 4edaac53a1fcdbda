"""Tables 1 and 3 at bench scale and the paper's claims read from their intervals (issue 12).

    .venv/bin/python bench/claims.py                       # the b-* experiments (reports/bench_claims.md)
    .venv/bin/python bench/claims.py --role full=my-full --role baseline=my-base --out /tmp/claims.md
    .venv/bin/python bench/claims.py --role nuscenes:full=ns-full-rerun      # one dataset's row only

Reads committed DVC experiments (their ``refs/exps`` commits, with git): each role of
:data:`pipeline.evaluation.claims.ROLES` names one experiment (``--role ROLE=EXPERIMENT``; defaults: the
``b-*`` names the queue commands below use). For each dataset it takes the rows whose
``metrics/<dataset>.json`` that experiment really produced (its model block matches the experiment's
params; an experiment run with targets of the other dataset only carries the workspace's metrics and is
left out), and writes

* one table per dataset: every row's abs_rel and a1 with their 95 % bootstrap intervals per condition at
  the primary cap, the trivial baselines, the depth net's parameters, and the CPU cost (train and evaluate
  wall seconds from the stage metrics);
* the paper's claims (:func:`pipeline.evaluation.claims.paper_claims`) with a verdict from the paired
  intervals and the evidence that decided it;
* the shared stages' cost (render, extract, CycleGAN, translate, pairs) and the test sets (frames per
  condition, metres of street the RobotCar test frames span, nuScenes test scenes), read from the
  experiments' cached outputs;
* the exact ``dvc exp run`` command of every row, rebuilt from its params against this checkout's
  params.yaml.

Also writes the figures as JSON beside the markdown (``--json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.config.loader import load_params  # noqa: E402
from pipeline.evaluation.claims import ROLES, ClaimResult, evaluate_claims, paper_claims  # noqa: E402
from pipeline.evaluation.clusters import cluster_plural, cluster_unit, frame_clusters  # noqa: E402
from pipeline.evaluation.experiments import dotted_get, per_image_table  # noqa: E402
from pipeline.models.summary import parameter_summary  # noqa: E402

#: dataset -> role -> experiment: RobotCar the b-t* runs, nuScenes the b-ns-* reruns on the bench world with
#: 24 training scenes per condition (experiments/bench_claims.sh)
DEFAULT_ROLES = {
    "robotcar": {"md2_day": "b-t1-md2-day", "md2_cyclegan": "b-t1-md2-cyclegan", "baseline": "b-t3-baseline",
                 "with_sd": "b-t3-with-sd", "with_gcpa": "b-t3-with-gcpa", "full": "b-t3-full"},
    "nuscenes": {"baseline": "b-ns-baseline", "with_sd": "b-ns-with-sd", "with_gcpa": "b-ns-with-gcpa",
                 "full": "b-ns-full"},
}
LABELS = {"md2_day": "Monodepth2, day only (Table 1)",
          "md2_cyclegan": "Monodepth2 + CycleGAN: the day model on night images translated to day (Table 1)",
          "baseline": "Baseline: day + translated images (Table 3)",
          "with_sd": "w/ L_sd (Table 3)", "with_gcpa": "w/ GCPA (Table 3)", "full": "Full (Tables 1, 3)"}
#: stage targets of the rows queued for one dataset only (shown in their command lines)
DEFAULT_TARGETS = {
    "robotcar": {"md2_day": "train@robotcar evaluate@robotcar", "md2_cyclegan": "train@robotcar evaluate@robotcar"},
    "nuscenes": {r: "train@nuscenes evaluate@nuscenes" for r in ("baseline", "with_sd", "with_gcpa", "full")},
}
DATASETS = {"robotcar": {"day": "day", "cap": 60}, "nuscenes": {"day": "day-clear", "cap": 80}}


def _flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def command_line(name: str, params: dict, base: dict, targets: str) -> str:
    """``dvc exp run -n NAME -S k=v ...`` for the params where this experiment differs from ``base``."""
    a, b = _flatten(params), _flatten(base)
    sets = []
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key) and key in a:
            value = a[key]
            text = json.dumps(value) if isinstance(value, (list, dict)) else ("null" if value is None else
                                                                             str(value).lower() if isinstance(
                                                                                 value, bool) else str(value))
            sets.append(f"-S {key}={text}")
    return " ".join(["dvc exp run --queue -n", name, *sets, *([targets] if targets else [])])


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


def experiment_refs() -> dict[str, str]:
    """Experiment name -> commit, from the ``refs/exps`` namespace DVC keeps (the last one wins for a name)."""
    out = subprocess.run(["git", "for-each-ref", "refs/exps", "--format=%(objectname) %(refname)"],
                         capture_output=True, text=True, cwd=ROOT, check=True)
    refs = {}
    for line in out.stdout.splitlines():
        sha, ref = line.split(" ", 1)
        refs[ref.rsplit("/", 1)[-1]] = sha
    return refs


def experiment_row(name: str, rev: str) -> dict:
    """``{name, rev, params, metrics}`` of one experiment commit, read with git (params.yaml and every JSON
    under metrics/ as committed): the rows ``dvc exp show`` would give, without walking every commit."""
    params = yaml.safe_load(_git_show(rev, "params.yaml") or "{}")
    listing = subprocess.run(["git", "ls-tree", "-r", "--name-only", rev, "metrics/"], capture_output=True,
                             text=True, cwd=ROOT, check=True).stdout.split()
    metrics = {}
    for path in listing:
        if path.endswith(".json"):
            try:
                metrics[path] = json.loads(_git_show(rev, path) or "{}")
            except json.JSONDecodeError:
                continue
    return {"name": name, "rev": rev, "params": params, "metrics": metrics}


def _git_show(rev: str, path: str) -> str | None:
    out = subprocess.run(["git", "show", f"{rev}:{path}"], capture_output=True, text=True, cwd=ROOT)
    return out.stdout if out.returncode == 0 else None


def cached_file(rev: str, out_path: str, relpath: str) -> Path | None:
    """A file of a DVC-tracked output folder ``out_path`` as experiment ``rev`` left it in the local cache."""
    lock = _git_show(rev, "dvc.lock")
    if lock is None:
        return None
    for stage in (yaml.safe_load(lock).get("stages") or {}).values():
        for out in stage.get("outs") or []:
            if out.get("path") == out_path and str(out.get("md5", "")).endswith(".dir"):
                md5 = out["md5"][:-4]
                listing = ROOT / ".dvc" / "cache" / "files" / "md5" / md5[:2] / (md5[2:] + ".dir")
                if not listing.is_file():
                    return None
                for entry in json.loads(listing.read_text()):
                    if entry["relpath"] == relpath:
                        f = ROOT / ".dvc" / "cache" / "files" / "md5" / entry["md5"][:2] / entry["md5"][2:]
                        return f if f.is_file() else None
    return None


def mean_depth_label(block: dict, dataset: str) -> str:
    """Row label of the mean-depth baseline, from how its metrics say it was estimated."""
    estimate = block.get("estimate")
    if not estimate:  # metrics of an evaluation before the baseline left whole clusters out
        return "trivial: leave-one-image-out per-pixel mean GT depth"
    return f"trivial: mean GT depth of other {cluster_plural(dataset)}, {estimate['cell_px']}-px cells"


def interim_frames(rev: str, dataset: str) -> pd.DataFrame | None:
    f = cached_file(rev, f"data/interim/{dataset}", "frames.parquet")
    return pd.read_parquet(f) if f is not None else None


def test_set(frames: pd.DataFrame | None) -> dict:
    """Test frames per condition, and (RobotCar) the metres of street they span / (nuScenes) test scenes."""
    if frames is None:
        return {}
    dataset = str(frames["dataset"].iloc[0])
    test = frames[(frames["split"] == "test") & (frames["role"] == "target")]
    train = frames[(frames["split"] == "train") & (frames["role"] == "target")]
    out: dict = {"train_targets": {c: int(n) for c, n in train.groupby("condition").size().items()}}
    for cond, group in test.groupby("condition"):
        group = group.sort_values("timestamp_us")
        entry: dict = {"frames": int(len(group)), "sequences": int(group["sequence"].nunique())}
        if dataset == "robotcar":
            pos = np.stack([np.asarray(t, dtype=float).reshape(4, 4)[:3, 3] for t in group["T_world_cam"]])
            entry["span_m"] = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
        out[str(cond)] = entry
    return out


def _ci(metrics: dict, cond: str, cap: str, metric: str) -> str:
    value = dotted_get(metrics, f"{cond}.{cap}.{metric}")
    if value is None:
        return ""
    ci = dotted_get(metrics, f"{cond}.ci.{cap}.{metric}")
    return f"{value:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else f"{value:.3f}"


def _fmt_diff(d) -> str:
    return f"{d.mean:+.3f} [{d.interval.low:+.3f}, {d.interval.high:+.3f}]"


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


def dataset_section(dataset: str, rows: dict[str, dict], base_params: dict, cfg, targets: dict[str, str],
                    confidence: float, resamples: int, seed: int) -> tuple[list[str], dict]:
    spec = DATASETS[dataset]
    cap = f"{spec['cap']}m"
    present = {role: row for role, row in rows.items() if scored_by(row, dataset)}
    skipped = sorted(set(rows) - set(present))
    out: dict = {"dataset": dataset, "cap_m": spec["cap"], "rows": {}, "skipped": skipped}
    lines = [f"## {dataset}", ""]
    if not present:
        return lines + ["No experiment of this benchmark scored this dataset.", ""], out
    first = present.get("full") or next(iter(present.values()))
    metrics0 = first["metrics"][f"metrics/{dataset}.json"]
    conditions = [c for c in metrics0 if isinstance(metrics0[c], dict) and cap in metrics0[c]]
    conditions = [spec["day"]] + [c for c in conditions if c != spec["day"]] if spec["day"] in conditions \
        else conditions
    frames = interim_frames(first["rev"], dataset)
    ts = test_set(frames)
    out["test_set"] = ts
    stretch_m, fallback_frames = cfg.eval.cluster_stretch_m, cfg.eval.cluster_fallback_frames
    clusters = frame_clusters(frames, stretch_m, fallback_frames) if frames is not None else None
    if clusters:
        out["clusters"] = len(set(clusters.values()))
    if ts:
        parts = []
        for c in conditions:
            e = ts.get(c) or ts.get("day-clear" if c == "day" else c) or {}
            if e:
                extra = f", {e['span_m'] / 1000:.2f} km of street" if "span_m" in e else \
                    f", {e['sequences']} scenes"
                parts.append(f"{c}: {e['frames']} frames{extra}")
        lines += [f"Test set: {'; '.join(parts)}. Training targets per condition: "
                  f"{', '.join(f'{k} {v}' for k, v in ts['train_targets'].items())}.", ""]
    head = ["row", "experiment", *(f"{c} {m}" for c in conditions for m in ("abs_rel", "a1")),
            "depth-net params", "train s (s/step)", "evaluate s"]
    lines += [f"abs_rel and a1 at {cap} ({metrics0.get('scaling', '')} scaling), value [{100 * confidence:g} % "
              "bootstrap interval over test images]; times: wall seconds on this machine's 2 CPU cores.", "",
              "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    tables = {}
    for role in ROLES:
        if role not in present:
            continue
        row = present[role]
        m = row["metrics"][f"metrics/{dataset}.json"]
        train = row["metrics"].get(f"metrics/train/{dataset}.json") or {}
        n_params = parameters(row["params"], cfg)
        steps = train.get("steps") or 0
        secs = train.get("seconds")
        per_step = f" ({secs / steps:.2f})" if secs and steps else ""
        vals = [LABELS[role], f"`{row['name']}`", *(_ci(m, c, cap, k) for c in conditions for k in ("abs_rel", "a1")),
                f"{n_params / 1e6:.3f} M", f"{secs:.0f}{per_step}" if secs is not None else "",
                f"{m.get('stage_seconds', 0):.0f}"]
        lines.append("| " + " | ".join(vals) + " |")
        table = per_image_table(row["rev"], f"reports/{dataset}_per_image.csv")
        if table is not None:
            tables[role] = table
        out["rows"][role] = {
            "experiment": row["name"], "rev": row["rev"], "parameters": n_params, "train_seconds": secs,
            "train_stage_seconds": train.get("stage_seconds"), "steps": steps,
            "evaluate_stage_seconds": m.get("stage_seconds"),
            "metrics": {c: {k: dotted_get(m, f"{c}.{cap}.{k}") for k in ("abs_rel", "a1")} for c in conditions},
            "intervals": {c: {k: dotted_get(m, f"{c}.ci.{cap}.{k}") for k in ("abs_rel", "a1")} for c in conditions},
            "command": command_line(row["name"], row["params"], base_params, targets.get(role, "")),
        }
    for base in ("flat", "mean_depth"):
        b = dotted_get(metrics0, f"baselines.{base}")
        if b:
            label = "trivial: flat map" if base == "flat" else mean_depth_label(b, dataset)
            lines.append("| " + " | ".join([label, "", *(_ci(b, c, cap, k) for c in conditions
                                                         for k in ("abs_rel", "a1")), "", "", ""]) + " |")
            out.setdefault("baselines", {})[base] = {c: {k: dotted_get(b, f"{c}.{cap}.{k}") for k in ("abs_rel", "a1")}
                                                     for c in conditions}
    if skipped:
        lines += ["", f"Not scored on {dataset} (run with the other dataset's targets only): "
                  + ", ".join(f"`{rows[r]['name']}` ({r})" for r in skipped) + "."]
    # claims
    challenging = [c for c in conditions if c != spec["day"]]
    results = evaluate_claims(paper_claims(challenging, spec["day"], roles=tuple(tables)), tables, spec["cap"],
                              confidence=confidence, resamples=resamples, seed=seed, clusters=clusters)
    unit = f"{cluster_plural(dataset)} (a cluster: a {cluster_unit(dataset, stretch_m, fallback_frames)})"
    lines += ["", f"### {dataset}: the paper's claims, read from the intervals", "",
              f"Verdict from abs_rel at {cap}: the {100 * confidence:g} % interval of the per-image difference over "
              f"the shared test images (paired; unpaired for day vs night), from a cluster bootstrap over {unit}"
              f" ({out.get('clusters', '?')} clusters over all conditions; images of one stretch or scene are "
              "correlated) and from the image-level bootstrap (after `images:`): a comparison is decided only "
              "when both intervals exclude 0 on the same side. a1's difference is evidence beside it "
              "(`pipeline/evaluation/claims.py`).", ""]
    lines += claim_lines(results)
    out["claims"] = [claim_json(r) for r in results]
    cost = shared_cost(first, dataset)
    out["shared_cost_seconds"] = cost
    lines += ["", "Shared stages (run once, cached for every row): "
              + ", ".join(f"{k} {v:.0f} s" for k, v in cost.items()) + "."]
    return lines + [""], out


def claim_lines(results: list[ClaimResult]) -> list[str]:
    lines = []
    for r in results:
        if r.verdict == "not run":
            lines.append(f"- {r.claim.text}: **not run** (needs {', '.join(r.missing)})")
            continue
        evidence = "; ".join(
            f"{c.comparison.describe()}: abs_rel {_fmt_diff(c.difference)}"
            + (f" (images: [{c.image_level.interval.low:+.3f}, {c.image_level.interval.high:+.3f}])"
               if c.image_level is not None else "")
            + "".join(f", {m} {_fmt_diff(d)}" for m, d in c.secondary.items()) + f" -> {c.verdict}"
            for c in r.results)
        lines.append(f"- {r.claim.text}: **{r.verdict}**. {evidence}")
    return lines


def claim_json(r: ClaimResult) -> dict:
    return {"key": r.claim.key, "text": r.claim.text, "verdict": r.verdict, "missing": list(r.missing),
            "comparisons": [{"comparison": c.comparison.describe(), "metric": c.metric, "difference": c.difference.mean,
                             "interval": c.difference.interval.as_list(), "images": c.difference.images,
                             "verdict": c.verdict,
                             "image_level_interval": c.image_level.interval.as_list() if c.image_level else None,
                             "secondary": {m: {"difference": d.mean, "interval": d.interval.as_list()}
                                           for m, d in c.secondary.items()}} for c in r.results]}


def cost_claim(sections: dict, cfg) -> list[str]:
    """GCPA's parameters (exact counts) and time (the rows' seconds per step, one run each)."""
    base_model = dataclasses.replace(cfg.model, gcpa=False)
    with_model = dataclasses.replace(cfg.model, gcpa=True, prompt="gcpa", cgpb=True)
    n0 = parameter_summary(base_model, cfg.pose)["depth_net"]
    s1 = parameter_summary(with_model, cfg.pose)
    added = s1["depth_net"] - n0
    breakdown = s1["prompt_breakdown"]
    without = added - breakdown.get("prompts", 0) - breakdown.get("cgpb", 0)
    lines = [f"- GCPA costs ~0.8 M parameters: **does not hold as built** ({added / 1e6:.3f} M added to the depth net "
             f"at N={cfg.model.num_prompts}, C=256; {without / 1e6:.3f} M without the CGPB and the prompt tensor, "
             "which is most likely what the paper counted: models.md §5). Exact counts, no interval needed."]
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
        lines.append("- GCPA costs little time: training seconds per step, one run per row, timed as the queue "
                     "ran (not isolated: whatever else ran on the machine is in them): "
                     + "; ".join(ratios) + ". A single timing per row carries no interval: `bench/train_step_time.py` "
                     "is the repeated measurement (issue 5 goal: <= 1.10x).")
    return lines


def header(rows: dict[str, dict]) -> list[str]:
    """What the rows share: world, training budget, pose regime, scaling (read from their params)."""
    def values(key):
        return sorted({str(dotted_get(r["params"], key)) for r in rows.values()})

    profile = values("train.profile")
    steps = sorted({(dotted_get(r["params"], f"train.profiles.{p}.epochs") or 0) *
                    (dotted_get(r["params"], f"train.profiles.{p}.steps_per_epoch") or 0)
                    for r in rows.values() for p in [dotted_get(r["params"], "train.profile")]})
    poses = values("pose.source")
    pose_text = {"gt": "the dataset's poses (`pose.source=gt`: RobotCar VO as extracted, nuScenes ego poses), "
                       "not the learned pose net", "learned": "the learned pose net (`pose.source=learned`)"}
    return ["# Bench claims: Tables 1 and 3 at bench scale, read from their intervals (issue 12)", "",
            "Generated by `bench/claims.py` from committed DVC experiments; rerun it to rebuild this file "
            "(the discussion at the end is `reports/bench_claims_notes.md`).", "",
            f"- World: synthetic profile {', '.join(values('synth.profile'))} (params.yaml `synth.profiles`), RobotCar "
            f"test stride {', '.join(values('extract.robotcar.test_stride'))}.",
            f"- Training: profile {', '.join(profile)} ({', '.join(str(s) for s in steps)} steps, from scratch: no "
            "ImageNet weights), one run per row, seed "
            f"{', '.join(values('train.seed'))}.",
            "- Poses: " + "; ".join(pose_text.get(p, p) for p in poses) + (
                ". Labelled as such: the learned regime learns day depth on RobotCar but its night depth is worse than "
                "with dataset poses (reports/bench_selfsup.md), which would confound every night claim."
                if poses == ["gt"] else "."),
            "- Table 1's \"Monodepth2 + CycleGAN\" (paper §4.3) is the day-trained Monodepth2 scoring night test "
            "images translated to day by the CycleGAN's G_B (`eval.test_time_translation=true`, stage "
            "`gan_translate_test`; its training is the day row's, restored from the run cache or retrained "
            "identically). RobotCar only: Table 1 is RobotCar's.",
            f"- Scoring: {', '.join(values('eval.scaling'))} scaling; intervals: percentile bootstrap over test images "
            "(consecutive frames are correlated, so they are optimistic; paired differences cancel what two rows "
            "share).", ""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--role", action="append", default=[], metavar="[DATASET:]ROLE=EXPERIMENT",
                    help=f"experiment of a role ({', '.join(ROLES)}), for both datasets or one "
                         f"(nuscenes:full=EXP); defaults: {DEFAULT_ROLES}")
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench_claims.md")
    ap.add_argument("--notes", type=Path, default=ROOT / "reports" / "bench_claims_notes.md",
                    help="hand-written discussion appended to the report when the file exists")
    ap.add_argument("--json", type=Path, default=ROOT / "reports" / "bench_claims.json")
    ap.add_argument("--targets", action="append", default=[], metavar="[DATASET:]ROLE=TARGETS",
                    help="stage targets a row was queued with (shown in its command line), e.g. "
                         f"'robotcar:md2_day=train@robotcar evaluate@robotcar'; defaults: {DEFAULT_TARGETS}")
    args = ap.parse_args()
    roles = {ds: dict(DEFAULT_ROLES[ds]) for ds in DATASETS}  # dataset -> role -> experiment
    for item in args.role:
        spec, _, name = item.partition("=")
        dataset, _, role = spec.rpartition(":")
        if role not in ROLES or not name or (dataset and dataset not in DATASETS):
            ap.error(f"--role {item!r}: expected [DATASET:]ROLE=EXPERIMENT with ROLE one of {ROLES} and DATASET "
                     f"one of {tuple(DATASETS)}")
        for ds in ([dataset] if dataset else DATASETS):
            roles[ds][role] = name
    targets = {ds: dict(DEFAULT_TARGETS[ds]) for ds in DATASETS}
    for item in args.targets:
        spec, _, t = item.partition("=")
        dataset, _, role = spec.rpartition(":")
        for ds in ([dataset] if dataset else DATASETS):
            targets[ds][role] = t
    cfg = load_params(args.params)
    base_params = yaml.safe_load(args.params.read_text())
    refs = experiment_refs()
    loaded = {name: experiment_row(name, refs[name]) for ds in roles.values() for name in ds.values() if name in refs}
    rows = {ds: {role: loaded[name] for role, name in r.items() if name in loaded} for ds, r in roles.items()}
    missing = sorted({f"{role}={name}" for r in roles.values() for role, name in r.items() if name not in loaded})
    confidence, resamples, seed = cfg.eval.confidence, cfg.eval.bootstrap_resamples, cfg.eval.bootstrap_seed
    lines, sections = header({n: row for n, row in loaded.items()}), {}
    for dataset in DATASETS:
        part, data = dataset_section(dataset, rows[dataset], base_params, cfg, targets[dataset], confidence,
                                     resamples, seed)
        lines += part
        sections[dataset] = data
    lines += ["## Cost of GCPA", ""] + cost_claim(sections, cfg) + [""]
    lines += ["## Commands", "", "Each row, as queued (the params where it differs from this checkout's params.yaml), "
              "then `dvc exp run --run-all --jobs 1`:", "", "```"]
    seen = set()
    for sec in sections.values():
        for role in ROLES:
            r = sec.get("rows", {}).get(role)
            if r and r["experiment"] not in seen:
                seen.add(r["experiment"])
                lines.append(r["command"])
    lines += ["```", ""]
    if missing:
        lines += [f"Experiments not found: {', '.join(missing)}.", ""]
    if args.notes.is_file():
        lines += [args.notes.read_text().rstrip(), ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    args.json.write_text(json.dumps({"roles": roles, "confidence": confidence, "resamples": resamples,
                                     "seed": seed, "datasets": sections}, indent=2, default=float) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out} and {args.json}")


if __name__ == "__main__":
    main()
