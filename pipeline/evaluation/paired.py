"""Paired comparisons of experiments scored on the same test images (``promptmono report --exps --baseline``).

Every ``evaluate`` run writes one row per (test image, cap) with the seven metrics
(``reports/<dataset>_per_image.csv``). Two experiments of one dataset are compared on the images both
scored, condition by condition and cap by cap: the mean per-image difference (experiment minus baseline)
and its paired-bootstrap interval (:func:`pipeline.evaluation.bootstrap.paired_difference`). A difference
whose interval excludes 0 is marked *decided*; for abs_rel a negative difference is an improvement, for
a1 a positive one. Images only one of the two scored are left out and counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from pipeline.evaluation.bootstrap import PairedDifference, paired_difference

#: the metrics compared (lower abs_rel is better, higher a1 is better)
PAIRED_METRICS = {"abs_rel": -1, "a1": +1}
#: columns that identify one scored image
KEY = ("frame_id", "condition", "cap_m")


@dataclass(frozen=True)
class PairedRow:
    experiment: str
    condition: str
    cap_m: float
    metric: str
    baseline_mean: float
    experiment_mean: float
    difference: PairedDifference
    unmatched: int  # images scored by only one of the two

    @property
    def verdict(self) -> str:
        """``better`` / ``worse`` when the interval excludes 0, else ``undecided``."""
        if not self.difference.decided:
            return "undecided"
        return "better" if self.difference.mean * PAIRED_METRICS[self.metric] > 0 else "worse"


def compare(
    name: str, table: pd.DataFrame, baseline: pd.DataFrame, confidence: float, resamples: int, seed: int
) -> list[PairedRow]:
    """Paired rows of one experiment's per-image table against the baseline's (module docstring)."""
    for label, t in (("experiment", table), ("baseline", baseline)):
        missing = [c for c in (*KEY, *PAIRED_METRICS) if c not in t.columns]
        if missing:
            raise ValueError(f"{label} per-image table lacks columns {missing}")
    key = list(KEY)
    a = baseline.assign(frame_id=baseline["frame_id"].astype(str))
    b = table.assign(frame_id=table["frame_id"].astype(str))
    merged = a.merge(b, on=key, suffixes=("_a", "_b"), how="outer", indicator=True)
    out = []
    for (condition, cap), group in merged.groupby(["condition", "cap_m"], sort=True):
        both = group[group["_merge"] == "both"].sort_values("frame_id")
        if both.empty:
            continue
        unmatched = int((group["_merge"] != "both").sum())
        for metric in PAIRED_METRICS:
            va, vb = both[f"{metric}_a"].to_numpy(float), both[f"{metric}_b"].to_numpy(float)
            diff = paired_difference(va, vb, confidence, resamples, seed)
            out.append(PairedRow(name, str(condition), float(cap), metric, float(va.mean()), float(vb.mean()),
                                 diff, unmatched))
    return out


def paired_markdown(dataset: str, baseline: str, rows: list[PairedRow], confidence: float) -> str:
    """One table per dataset: experiment, condition, cap, metric, baseline and experiment means, the difference
    with its interval, and the verdict."""
    pct = f"{100 * confidence:g} %"
    lines = [f"### {dataset}: paired differences against `{baseline}` (experiment - baseline, {pct} paired "
             "bootstrap over the shared test images)", "",
             "| experiment | condition | cap | metric | baseline | experiment | difference | interval | images | "
             "verdict |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        d = r.difference
        verdict = f"**{r.verdict}**" if r.verdict != "undecided" else r.verdict
        lines.append(f"| {r.experiment} | {r.condition} | {r.cap_m:g} m | {r.metric} | {r.baseline_mean:.3f} | "
                     f"{r.experiment_mean:.3f} | {d.mean:+.3f} | [{d.interval.low:+.3f}, {d.interval.high:+.3f}] | "
                     f"{d.images}{f' ({r.unmatched} unmatched)' if r.unmatched else ''} | {verdict} |")
    return "\n".join(lines) + "\n"
