"""Experiments compared with one baseline on the same test images (``promptmono report --exps --baseline``).

Every ``evaluate`` run writes one row per (test image, cap) with the seven metrics and the image's cluster
(``reports/<dataset>_per_image.csv``). A configuration is one or more runs (seeds, ``train.seed``); it is compared
with the baseline's configuration on the images both scored, condition by condition and cap by cap, runs paired
by seed. The difference (experiment minus baseline) and its verdict come from the project's one rule
(:mod:`pipeline.evaluation.verdict`, through :func:`pipeline.evaluation.claims.compare_one`: the claim
"experiment better than baseline"): **better** when it holds, **worse** when it does not hold, otherwise
**cannot be decided** (always below :data:`~pipeline.evaluation.verdict.MIN_CLUSTERS` clusters of the
condition, which the label then counts). Where the compared runs are single seeds the interval holds test-set
noise only, and every label says that training noise is not in it. Lower abs_rel is better, higher a1 is better.
Images only one of the two scored are left out and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Mapping

import numpy as np
import pandas as pd

from pipeline.evaluation.claims import Comparison, ComparisonResult, compare_one, runs_of, verdict_label
from pipeline.evaluation.verdict import DOES_NOT_HOLD, HOLDS

#: the metrics compared (lower abs_rel is better, higher a1 is better)
PAIRED_METRICS = ("abs_rel", "a1")
#: columns that identify one scored image
KEY = ("frame_id", "condition", "cap_m")
WORDS = {HOLDS: "better", DOES_NOT_HOLD: "worse"}
#: appended to the table's header when a row compares single seeds
ONE_SEED_HEADER = (" A row of one seed (1 x clusters) has no seed component: training noise is not in its interval, "
                   "and its verdict says so.")


@dataclass(frozen=True)
class PairedRow:
    experiment: str
    condition: str
    cap_m: float
    result: ComparisonResult  # the claim "experiment better than baseline" on this condition, cap and metric
    images: int  # images both scored
    unmatched: int  # images scored by only one of the two (any seed)

    @property
    def metric(self) -> str:
        return self.result.metric

    @property
    def verdict(self) -> str:
        """``better`` / ``worse`` / ``cannot be decided ...``, with the qualifiers of :func:`claims.verdict_label`."""
        return verdict_label(self.result.verdict, self.result.estimate, WORDS)


def _check_columns(label: str, table: pd.DataFrame) -> None:
    missing = [c for c in (*KEY, *PAIRED_METRICS) if c not in table.columns]
    if missing:
        raise ValueError(f"{label} per-image table lacks columns {missing}")


def _shared(runs: Mapping[Hashable, pd.DataFrame], keys: pd.MultiIndex) -> dict[Hashable, pd.DataFrame]:
    return {s: t[pd.MultiIndex.from_frame(t[list(KEY)]).isin(keys)] for s, t in runs.items()}


def _keys(runs: Mapping[Hashable, pd.DataFrame]) -> pd.MultiIndex:
    """The (frame, condition, cap) every run of the row scored."""
    keys = None
    for table in runs.values():
        k = pd.MultiIndex.from_frame(table[list(KEY)])
        keys = k if keys is None else keys.intersection(k)
    return keys


def _with_text_ids(runs: Mapping[Hashable, pd.DataFrame]) -> dict[Hashable, pd.DataFrame]:
    return {s: t.assign(frame_id=t["frame_id"].astype(str), cap_m=t["cap_m"].astype(float)) for s, t in runs.items()}


def compare(name: str, table, baseline, confidence: float, clusters: Mapping[str, Hashable] | None = None,
            baseline_name: str = "baseline") -> list[PairedRow]:
    """Paired rows of one experiment (a per-image table, with a ``seed`` column for several runs, or a mapping
    seed -> table) against the baseline's (module docstring). Cluster labels: ``clusters`` (frame id -> label)
    or the tables' ``cluster`` column."""
    if name == baseline_name:
        raise ValueError(f"the experiment and the baseline are both called {name!r}")
    x_runs, b_runs = _with_text_ids(runs_of(table)), _with_text_ids(runs_of(baseline))
    for label, runs in (("experiment", x_runs), ("baseline", b_runs)):
        for t in runs.values():
            _check_columns(label, t)
    x_keys, b_keys = _keys(x_runs), _keys(b_runs)
    both = x_keys.intersection(b_keys)
    rows = {name: _shared(x_runs, both), baseline_name: _shared(b_runs, both)}
    every = x_keys.union(b_keys).to_frame(index=False)
    shared = both.to_frame(index=False)
    out = []
    for (condition, cap), group in shared.groupby(["condition", "cap_m"], sort=True):
        unmatched = int(((every["condition"] == condition) & (every["cap_m"] == cap)).sum()) - len(group)
        comparison = Comparison(name, str(condition), y=baseline_name)
        for metric in PAIRED_METRICS:
            result = compare_one(comparison, rows, float(cap), metric, (), confidence, clusters)
            out.append(PairedRow(name, str(condition), float(cap), result, len(group), unmatched))
    return out


def _mean_sd(row) -> str:
    if len(row.per_seed) == 1:
        return f"{row.mean:.4f}"
    return f"{row.mean:.4f} ± {row.seed_sd:.4f}"


def _interval(e) -> str:
    if not (np.isfinite(e.low) and np.isfinite(e.high)):
        return "none (no spread to estimate)"
    return f"[{e.low:+.4f}, {e.high:+.4f}]"


def paired_markdown(dataset: str, baseline: str, rows: list[PairedRow], confidence: float) -> str:
    """One table per dataset: experiment, condition, cap, metric, baseline and experiment means (± seed standard
    deviation), the difference with its interval, every seed's own difference, what the interval holds, and the
    verdict."""
    pct = f"{100 * confidence:g} %"
    lines = [f"### {dataset}: differences from `{baseline}` (experiment - baseline on the shared test images)", "",
             f"{pct} t interval over seeds x clusters of test images (pipeline/evaluation/verdict.py); means weigh "
             "every cluster equally, ± is the standard deviation over seeds."
             + (ONE_SEED_HEADER if any(not r.result.estimate.training_noise_included for r in rows) else ""), "",
             "| experiment | condition | cap | metric | baseline | experiment | difference | interval | per seed | "
             "seeds x clusters (images) | verdict |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        e = r.result.estimate
        verdict = r.verdict if r.verdict.startswith("cannot") else f"**{r.verdict}**"
        left = "; ".join(f"{n} seeds {', '.join(map(str, s))} unpaired" for n, s in r.result.left_out.items())
        size = f"{e.seeds} x {e.clusters} ({r.images}{f', {r.unmatched} unmatched' if r.unmatched else ''})"
        lines.append(f"| {r.experiment} | {r.condition} | {r.cap_m:g} m | {r.metric} | {_mean_sd(r.result.rows[1])} | "
                     f"{_mean_sd(r.result.rows[0])} | {e.mean:+.4f} | {_interval(e)} | "
                     f"{r.result.per_seed()}{f' ({left})' if left else ''} | {size} | {verdict} |")
    return "\n".join(lines) + "\n"
