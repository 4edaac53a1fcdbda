"""The paper's claims read from intervals, never from point values (``bench/claims.py`` writes
``reports/bench_claims.md``).

A claim is one or more *comparisons*. A comparison says "experiment ``x`` is better than ``y`` on
``condition``" (both scored on the same test images: a paired bootstrap of the per-image difference) or
"experiment ``x`` is worse on ``condition`` than on ``than``" (two image sets: an unpaired bootstrap). It is
read from the interval of its difference in the primary metric:

* **holds** when the interval excludes 0 on the claimed side,
* **does not hold** when it excludes 0 on the other side,
* **cannot be decided at this size** otherwise (the test set is too small to tell the two apart).

Images of one drive are correlated (neighbouring frames of a stretch of street, the keyframes of one
scene), so an image-level bootstrap is optimistic. Given ``clusters`` (frame id -> a stretch or scene
label) a cluster bootstrap (whole clusters resampled) is run as well, and a comparison is decided only
when both intervals, the cluster one and the image-level one, exclude 0 on the same side: with few
clusters (four scenes) the cluster interval can itself come out narrower than the image-level one.

A claim of several comparisons (``Full is best at night``: better than every other row) holds when every
comparison holds, does not hold when any does not, and cannot be decided otherwise. The secondary metric's
difference (a1) is carried beside each comparison as evidence but does not change the verdict, so one
metric decides and nothing is picked after the fact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Mapping, Sequence

import numpy as np
import pandas as pd

from pipeline.evaluation.bootstrap import PairedDifference, paired_difference, unpaired_difference

HOLDS = "holds"
DOES_NOT_HOLD = "does not hold"
UNDECIDED = "cannot be decided at this size"
#: the rows of the benchmark: Monodepth2 on day images (Table 1); the same day model tested on night images
#: translated to day by the CycleGAN (Table 1's "Monodepth2 + CycleGAN", eval.test_time_translation); the
#: siamese scheme on day + translated images without L_sd and GCPA (Table 3's Baseline), w/ L_sd, w/ GCPA, Full
ROLES = ("md2_day", "md2_cyclegan", "baseline", "with_sd", "with_gcpa", "full")
#: +1: higher is better; -1: lower is better
ORIENTATION = {"abs_rel": -1, "sq_rel": -1, "rmse": -1, "rmse_log": -1, "a1": +1, "a2": +1, "a3": +1}


@dataclass(frozen=True)
class Comparison:
    """``x`` better than ``y`` on ``condition`` (paired), or, with ``than`` set and ``y`` empty, ``x`` worse on
    ``condition`` than on ``than`` (unpaired)."""

    x: str
    condition: str
    y: str = ""
    than: str = ""

    def __post_init__(self):
        if bool(self.y) == bool(self.than):
            raise ValueError("a comparison names either another experiment (y) or another condition (than)")

    @property
    def paired(self) -> bool:
        return bool(self.y)

    def describe(self) -> str:
        if self.paired:
            return f"{self.x} better than {self.y} ({self.condition})"
        return f"{self.x} worse at {self.condition} than at {self.than}"


@dataclass(frozen=True)
class Claim:
    key: str
    text: str  # the paper's claim in plain words
    comparisons: tuple[Comparison, ...]


@dataclass(frozen=True)
class ComparisonResult:
    comparison: Comparison
    metric: str
    difference: PairedDifference  # x - y (paired) or x@condition - x@than (unpaired), in metric units
    verdict: str
    secondary: dict[str, PairedDifference]  # the same difference in other metrics (evidence only)
    image_level: PairedDifference | None = None  # with clusters: the image-level interval, for comparison


@dataclass(frozen=True)
class ClaimResult:
    claim: Claim
    verdict: str
    results: tuple[ComparisonResult, ...]
    missing: tuple[str, ...]  # experiments a comparison needs that were not run


def directional_verdict(difference: PairedDifference, claimed_sign: int) -> str:
    """``holds`` when the interval lies wholly on the claimed side of 0 (``claimed_sign`` +1: the difference is
    claimed positive, -1: negative), ``does not hold`` when wholly on the other side, else undecided."""
    if claimed_sign not in (-1, 1):
        raise ValueError(f"claimed_sign must be +1 or -1, got {claimed_sign}")
    low, high = difference.interval.low * claimed_sign, difference.interval.high * claimed_sign
    if claimed_sign < 0:
        low, high = high, low
    if low > 0:
        return HOLDS
    if high < 0:
        return DOES_NOT_HOLD
    return UNDECIDED


def _agree(a: str, b: str) -> str:
    return a if a == b else UNDECIDED


def combine(verdicts: Sequence[str]) -> str:
    """All comparisons hold -> holds; any does not -> does not hold; else undecided (module docstring)."""
    if not verdicts:
        raise ValueError("a claim needs at least one comparison")
    if any(v == DOES_NOT_HOLD for v in verdicts):
        return DOES_NOT_HOLD
    if all(v == HOLDS for v in verdicts):
        return HOLDS
    return UNDECIDED


def _values(table: pd.DataFrame, condition: str, cap_m: float, metric: str) -> pd.Series:
    rows = table[(table["condition"] == condition) & np.isclose(table["cap_m"].astype(float), cap_m)]
    return rows.set_index(rows["frame_id"].astype(str))[metric].sort_index()


def _labels(clusters: Mapping[str, Hashable] | None, index: pd.Index) -> list | None:
    if clusters is None:
        return None
    missing = [i for i in index if i not in clusters]
    if missing:
        raise ValueError(f"no cluster label for {len(missing)} test images (e.g. {missing[0]})")
    return [clusters[i] for i in index]


def compare_one(
    comparison: Comparison, tables: Mapping[str, pd.DataFrame], cap_m: float, metric: str,
    secondary: Sequence[str], confidence: float, resamples: int, seed: int,
    clusters: Mapping[str, Hashable] | None = None,
) -> ComparisonResult:
    """One comparison on the per-image tables (``frame_id, condition, cap_m, <metrics>``) of its experiments.
    Paired comparisons use the images both experiments scored; they must be the same set (a benchmark whose
    rows saw different test images cannot be read pairwise). With ``clusters`` (frame id -> label: a scene,
    a stretch of street) the interval that decides is a cluster bootstrap's; the image-level one is kept
    beside it (``image_level``)."""
    diffs, image_level = {}, None
    for m in (metric, *secondary):
        xs = _values(tables[comparison.x], comparison.condition, cap_m, m)
        if xs.empty:
            raise ValueError(f"{comparison.x} has no {comparison.condition} images at {cap_m:g} m")
        if comparison.paired:
            ys = _values(tables[comparison.y], comparison.condition, cap_m, m)
            if set(xs.index) != set(ys.index):
                raise ValueError(f"{comparison.x} and {comparison.y} scored different {comparison.condition} "
                                 f"images ({len(xs)} vs {len(ys)}, {len(set(xs.index) ^ set(ys.index))} unshared)")
            a, b = ys.to_numpy(float), xs.loc[ys.index].to_numpy(float)
            diffs[m] = paired_difference(a, b, confidence, resamples, seed, _labels(clusters, ys.index))
            if m == metric and clusters is not None:
                image_level = paired_difference(a, b, confidence, resamples, seed)
        else:
            base = _values(tables[comparison.x], comparison.than, cap_m, m)
            if base.empty:
                raise ValueError(f"{comparison.x} has no {comparison.than} images at {cap_m:g} m")
            a, b = base.to_numpy(float), xs.to_numpy(float)
            diffs[m] = unpaired_difference(a, b, confidence, resamples, seed, _labels(clusters, base.index),
                                           _labels(clusters, xs.index))
            if m == metric and clusters is not None:
                image_level = unpaired_difference(a, b, confidence, resamples, seed)
    # paired: claimed "x better than y" -> the difference x - y has the sign of the metric's orientation;
    # unpaired: claimed "x worse at condition" -> the opposite sign
    claimed = ORIENTATION[metric] * (1 if comparison.paired else -1)
    verdict = directional_verdict(diffs[metric], claimed)
    if image_level is not None:  # few clusters make a cluster interval unreliable too: both must agree
        verdict = _agree(verdict, directional_verdict(image_level, claimed))
    return ComparisonResult(comparison, metric, diffs[metric], verdict, {m: diffs[m] for m in secondary},
                            image_level)


def evaluate_claims(
    claims: Sequence[Claim], tables: Mapping[str, pd.DataFrame], cap_m: float, metric: str = "abs_rel",
    secondary: Sequence[str] = ("a1",), confidence: float = 0.95, resamples: int = 2000, seed: int = 0,
    clusters: Mapping[str, Hashable] | None = None,
) -> list[ClaimResult]:
    """Every claim whose experiments were all run gets a verdict; the others are returned with ``missing``
    set and the verdict ``not run``."""
    out = []
    for claim in claims:
        needed = sorted({n for c in claim.comparisons for n in (c.x, c.y) if n})
        missing = tuple(n for n in needed if n not in tables)
        if missing:
            out.append(ClaimResult(claim, "not run", (), missing))
            continue
        results = tuple(compare_one(c, tables, cap_m, metric, secondary, confidence, resamples, seed, clusters)
                        for c in claim.comparisons)
        out.append(ClaimResult(claim, combine([r.verdict for r in results]), results, ()))
    return out


def paper_claims(challenging: Sequence[str], day: str, roles: Sequence[str] = ROLES) -> list[Claim]:
    """The paper's depth claims (abstract, §4.3-4.4) for each challenging condition, over the roles of
    :data:`ROLES`. ``Full is the best`` compares ``full`` with every other trained row in ``roles`` (the rows
    that were run; the test-time translation row has its own claim); the other claims need their two roles
    and are reported ``not run`` without them."""
    others = [r for r in ROLES if r not in ("full", "md2_cyclegan") and r in roles]
    claims = []
    for cond in challenging:
        claims += [
            Claim(f"day_trained_loses_{cond}", f"A day-trained model loses accuracy at {cond}",
                  (Comparison("md2_day", cond, than=day),)),
            Claim(f"translations_help_{cond}", f"Training on CycleGAN translations recovers part of it at {cond}",
                  (Comparison("baseline", cond, y="md2_day"),)),
            Claim(f"test_time_translation_helps_{cond}",
                  f"Translating {cond} test images to day recovers part of it (Monodepth2 + CycleGAN, Table 1)",
                  (Comparison("md2_cyclegan", cond, y="md2_day"),)),
            Claim(f"full_beats_test_time_translation_{cond}",
                  f"Full beats the day model on test images translated to day at {cond} (Table 1)",
                  (Comparison("full", cond, y="md2_cyclegan"),)),
            Claim(f"sd_helps_{cond}", f"L_sd helps at {cond}", (Comparison("with_sd", cond, y="baseline"),)),
            Claim(f"gcpa_helps_{cond}", f"GCPA helps at {cond}", (Comparison("with_gcpa", cond, y="baseline"),)),
            Claim(f"full_best_{cond}", f"Full is the best model at {cond}",
                  tuple(Comparison("full", cond, y=r) for r in others) or (Comparison("full", cond, y="baseline"),)),
        ]
    return claims
