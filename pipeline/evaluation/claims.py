"""The paper's claims decided by the project's one verdict rule (``bench/claims.py`` writes
``reports/bench_claims.md``; ``report --exps --baseline`` reads its comparisons through :func:`compare_one`).

A claim is one or more *comparisons*. A comparison says "row ``x`` is better than row ``y`` on ``condition``"
(both scored on the same test images: a *paired* difference) or "row ``x`` is worse on ``condition`` than on
``than``" (two image sets of one row: an *unpaired* difference). One metric decides (``abs_rel`` unless told
otherwise); the others (``a1``) are carried beside it as evidence and change nothing, so nothing is picked after
the fact.

What a row is: the per-image tables (``frame_id, condition, cap_m, <metrics>[, cluster]``, as ``evaluate`` writes
``reports/<dataset>_per_image.csv``) of one configuration trained with one or more seeds, given as a table with a
``seed`` column, a mapping ``seed -> table``, or a table without a ``seed`` column (one run of an unknown seed).
Rows are *paired by seed*: a comparison of two rows uses the seeds both have (two runs with one seed share data
order and initial weights); the seeds only one row has are left out and named.

The rule is :mod:`pipeline.evaluation.verdict`'s and nothing else: the difference per seed and per cluster of test
images (a stretch of a RobotCar run, a nuScenes scene: :mod:`pipeline.evaluation.clusters`; the labels come from
the tables' ``cluster`` column or a ``clusters`` mapping), its t interval with a seed and a cluster variance
component, and

* **holds** when the interval excludes 0 on the claimed side,
* **does not hold** when it excludes 0 on the other side,
* **cannot be decided** otherwise, and whatever the interval when a condition has fewer than
  :data:`pipeline.evaluation.verdict.MIN_CLUSTERS` clusters (the label then says how many there are).

A claim of several comparisons ("Full is best at night": better than every other row) holds when every comparison
holds at the claim's confidence (intersection-union), does not hold when one of them goes the other way at the
Bonferroni-corrected confidence :func:`pipeline.evaluation.verdict.corrected_confidence`, and cannot be decided
otherwise (:func:`pipeline.evaluation.verdict.combine`). With one seed a row's training noise is not in the
interval: every label then says so (``holds (one seed: training noise is not in the interval)``).

The transfer gap. With ``eval.translated_day_test`` the tables also hold ``night_translated``
(``day-rain_translated``): the day test frames translated to night by the GAN, scored against their day GT
(:mod:`pipeline.evaluation.translated`). The module claims (translations, L_sd, GCPA, Full) are then made on them
too (``sd_helps_night_translated``, ...), and per row :func:`transfer_gap_claims` compares the row's night frames
with its translated night frames: an unpaired difference of the row's means (two different image sets, night's
and day's, each with its own clusters) with the verdict rule's unpaired interval. A module that helps on the
translated frames but not on the night frames, in rows that show a gap, meets the translation's gap to the test
set's night rather than a failure of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Hashable, Mapping, Sequence, Union

import numpy as np
import pandas as pd

from pipeline.evaluation.testset import is_translated, rendered_key, translated_key
from pipeline.evaluation.verdict import (
    DOES_NOT_HOLD,
    HOLDS,
    MIN_CLUSTERS,
    ONE_SEED,
    UNDECIDED,
    Estimate,
    combine,
    corrected_confidence,
    decide,
    paired_estimate,
    unpaired_estimate,
)

#: what a comparison or a claim that was run can come out as (verdict.py's words)
VERDICTS = (HOLDS, DOES_NOT_HOLD, UNDECIDED)
NOT_RUN = "not run"
#: the seed label of a per-image table without a ``seed`` column (one run whose seed the table does not say)
UNKNOWN_SEED = "unknown"
#: the rows of the benchmark: Monodepth2 on day images (Table 1); the same day model tested on night images
#: translated to day by the CycleGAN (Table 1's "Monodepth2 + CycleGAN", eval.test_time_translation); the
#: siamese scheme on day + translated images without L_sd and GCPA (Table 3's Baseline), w/ L_sd, w/ GCPA, Full
ROLES = ("md2_day", "md2_cyclegan", "baseline", "with_sd", "with_gcpa", "full")
#: +1: higher is better; -1: lower is better
ORIENTATION = {"abs_rel": -1, "sq_rel": -1, "rmse": -1, "rmse_log": -1, "a1": +1, "a2": +1, "a3": +1}

#: one row: a per-image table (with or without a ``seed`` column) or a mapping seed -> per-image table
Row = Union[pd.DataFrame, Mapping[Hashable, pd.DataFrame]]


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

    @property
    def reference(self) -> tuple[str, str]:
        """(row, condition) the difference is taken from: ``x - y`` on ``condition``, or ``x@condition - x@than``."""
        return (self.y, self.condition) if self.paired else (self.x, self.than)

    def claimed_sign(self, metric: str) -> int:
        """The sign of the difference the comparison claims: "x better than y" -> the metric's orientation;
        "x worse at condition" -> the opposite."""
        return ORIENTATION[metric] * (1 if self.paired else -1)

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
class RowMean:
    """A row's metric on one image set: per seed, the mean over clusters of the cluster means (the weights of the
    verdict's estimate, so the difference of two rows' means is the estimate), and their mean and spread."""

    label: str  # "full (night)"
    per_seed: tuple[float, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.per_seed))

    @property
    def seed_sd(self) -> float:
        """Standard deviation over seeds (n - 1); nan with one seed."""
        return float(np.std(self.per_seed, ddof=1)) if len(self.per_seed) > 1 else float("nan")

    def describe(self) -> str:
        if len(self.per_seed) == 1:
            return f"{self.label} {self.mean:.4f} (one seed)"
        return f"{self.label} {self.mean:.4f} ± {self.seed_sd:.4f}"


@dataclass(frozen=True)
class ComparisonResult:
    comparison: Comparison
    metric: str
    estimate: Estimate  # x - y (paired) or x@condition - x@than (unpaired), in metric units, at the confidence
    verdict: str  # decided at the claim's confidence
    against: str  # decided at ``against_confidence``: what a claim of several comparisons reads "does not hold" from
    against_confidence: float
    seeds: tuple[Hashable, ...]  # the seeds paired, in the order of estimate.per_seed
    rows: tuple[RowMean, RowMean]  # the x side and the reference side, in the deciding metric
    secondary: dict[str, Estimate] = field(default_factory=dict)  # the same difference in other metrics (evidence)
    left_out: dict[str, tuple[Hashable, ...]] = field(default_factory=dict)  # row -> seeds the other row lacks

    @property
    def label(self) -> str:
        return verdict_label(self.verdict, self.estimate)

    def per_seed(self) -> str:
        """``seed 0 +0.012, seed 1 +0.020``: each paired seed's own difference."""
        return ", ".join(f"seed {s} {d:+.4f}" for s, d in zip(self.seeds, self.estimate.per_seed))


@dataclass(frozen=True)
class ClaimResult:
    claim: Claim
    verdict: str
    results: tuple[ComparisonResult, ...]
    missing: tuple[str, ...]  # experiments a comparison needs that were not run

    @property
    def label(self) -> str:
        """The verdict, with why it cannot be decided (too few clusters) or that training noise is left out."""
        if not self.results:
            return self.verdict
        fewest = min(self.results, key=lambda r: r.estimate.clusters).estimate
        if self.verdict == UNDECIDED and fewest.clusters < MIN_CLUSTERS:
            return verdict_label(UNDECIDED, fewest)
        one_seed = next((r.estimate for r in self.results if not r.estimate.training_noise_included), None)
        return verdict_label(self.verdict, one_seed) if one_seed is not None else self.verdict


def verdict_label(verdict: str, estimate: Estimate, words: Mapping[str, str] | None = None,
                  min_clusters: int = MIN_CLUSTERS) -> str:
    """The verdict in words (``words`` renames holds / does not hold, e.g. to better / worse): ``cannot be decided
    (3 clusters < 5)`` below ``min_clusters``, and every label of a one-seed comparison, decided or not, says that
    training noise is not in its interval (``holds (one seed: training noise is not in the interval)``)."""
    notes = []
    if estimate.clusters < min_clusters:
        plural = "cluster" if estimate.clusters == 1 else "clusters"
        verdict = UNDECIDED
        notes.append(f"{estimate.clusters} {plural} < {min_clusters}")
    if not estimate.training_noise_included:
        notes.append(ONE_SEED)
    word = (words or {}).get(verdict, verdict)
    return f"{word} ({'; '.join(notes)})" if notes else word


def _seed_order(seed: Hashable) -> tuple:
    text = str(seed)
    return (0, int(text), "") if text.lstrip("-").isdigit() else (1, 0, text)


def runs_of(row: Row) -> dict[Hashable, pd.DataFrame]:
    """seed -> per-image table of one run, in seed order (module docstring: what a row is)."""
    if isinstance(row, pd.DataFrame):
        if "seed" not in row.columns:
            return {UNKNOWN_SEED: row}
        row = {seed: table for seed, table in row.groupby("seed", sort=False)}
    if not row:
        raise ValueError("a row needs at least one run")
    return {seed: row[seed] for seed in sorted(row, key=_seed_order)}


def _image_values(run: pd.DataFrame, condition: str, cap_m: float) -> pd.DataFrame:
    """The run's rows of ``condition`` at ``cap_m``, indexed by frame id (as text), in frame id order."""
    rows = run[(run["condition"] == condition) & np.isclose(run["cap_m"].astype(float), cap_m)]
    rows = rows.set_index(rows["frame_id"].astype(str)).sort_index()
    if rows.index.has_duplicates:
        raise ValueError(f"a run scored a {condition} image twice at {cap_m:g} m")
    return rows


def _image_set(name: str, runs: Mapping[Hashable, pd.DataFrame], seeds: Sequence[Hashable], condition: str,
               cap_m: float) -> list[pd.DataFrame]:
    """Per seed, the row's images of ``condition``; every seed must have scored the same images."""
    sets = [_image_values(runs[s], condition, cap_m) for s in seeds]
    if sets[0].empty:
        raise ValueError(f"{name} has no {condition} images at {cap_m:g} m")
    for s, images in zip(seeds[1:], sets[1:]):
        if not images.index.equals(sets[0].index):
            raise ValueError(f"{name}'s runs of seeds {seeds[0]} and {s} scored different {condition} images")
    return sets


def _cluster_labels(named_runs: Sequence[tuple[str, pd.DataFrame]], clusters: Mapping[str, Hashable] | None
                    ) -> Mapping[str, Hashable]:
    """Frame id -> cluster label: ``clusters`` when given, else the tables' ``cluster`` column (a frame must have
    one label in every table)."""
    if clusters is not None:
        return {str(k): v for k, v in clusters.items()}
    labels: dict[str, Hashable] = {}
    for name, run in named_runs:
        if "cluster" not in run.columns:
            raise ValueError(f"the per-image table of {name} has no `cluster` column and no clusters were given: "
                             "the verdict needs the test images' clusters (pipeline/evaluation/clusters.py)")
        for frame, label in zip(run["frame_id"].astype(str), run["cluster"]):
            if pd.isna(label) or str(label) == "":
                raise ValueError(f"{name}: test image {frame} has no cluster label")
            if labels.setdefault(frame, str(label)) != str(label):
                raise ValueError(f"test image {frame} is in cluster {labels[frame]} in one table and {label} in "
                                 f"{name}'s")
    return labels


def _labels_of(index: pd.Index, labels: Mapping[str, Hashable]) -> list[Hashable]:
    missing = [i for i in index if i not in labels]
    if missing:
        raise ValueError(f"no cluster label for {len(missing)} test images (e.g. {missing[0]})")
    return [labels[i] for i in index]


def _row_mean(label: str, values: np.ndarray, clusters: Sequence[Hashable]) -> RowMean:
    """(seeds, images) -> per seed the mean over clusters of the cluster means (see :class:`RowMean`)."""
    frame = pd.DataFrame(values.T)
    frame["cluster"] = [str(c) for c in clusters]
    return RowMean(label, tuple(float(v) for v in frame.groupby("cluster").mean().mean(axis=0)))


def _paired_seeds(comparison: Comparison, runs: Mapping[str, Mapping[Hashable, pd.DataFrame]]
                  ) -> tuple[list[Hashable], dict[str, tuple[Hashable, ...]]]:
    x = list(runs[comparison.x])
    if not comparison.paired:
        return x, {}
    y = list(runs[comparison.y])
    shared = [s for s in x if s in y]
    if not shared:
        raise ValueError(f"{comparison.x} (seeds {', '.join(map(str, x))}) and {comparison.y} (seeds "
                         f"{', '.join(map(str, y))}) share no seed: rows are paired by seed")
    left_out = {n: tuple(s for s in runs[n] if s not in shared) for n in (comparison.x, comparison.y)}
    return shared, {n: s for n, s in left_out.items() if s}


def compare_one(
    comparison: Comparison, tables: Mapping[str, Row], cap_m: float, metric: str = "abs_rel",
    secondary: Sequence[str] = ("a1",), confidence: float = 0.95, clusters: Mapping[str, Hashable] | None = None,
    comparisons_in_claim: int = 1,
) -> ComparisonResult:
    """One comparison (module docstring) on the rows ``tables`` (row name -> per-image tables of its seeds).

    A paired comparison needs both rows to have scored the same images (a benchmark whose rows saw different test
    images cannot be read pairwise). ``clusters`` (frame id -> label) overrides the tables' ``cluster`` column.
    ``comparisons_in_claim`` sets the confidence of ``against``: :func:`verdict.corrected_confidence`."""
    runs = {n: runs_of(tables[n]) for n in {comparison.x, comparison.reference[0]}}
    seeds, left_out = _paired_seeds(comparison, runs)
    ref_name, ref_condition = comparison.reference
    x_sets = _image_set(comparison.x, runs[comparison.x], seeds, comparison.condition, cap_m)
    ref_sets = _image_set(ref_name, runs[ref_name], seeds, ref_condition, cap_m)
    if comparison.paired and not x_sets[0].index.equals(ref_sets[0].index):
        unshared = len(x_sets[0].index.symmetric_difference(ref_sets[0].index))
        raise ValueError(f"{comparison.x} and {ref_name} scored different {comparison.condition} images "
                         f"({len(x_sets[0])} vs {len(ref_sets[0])}, {unshared} unshared)")
    labels = _cluster_labels([(n, runs[n][s]) for n in runs for s in seeds], clusters)
    x_clusters, ref_clusters = _labels_of(x_sets[0].index, labels), _labels_of(ref_sets[0].index, labels)
    against_confidence = corrected_confidence(confidence, comparisons_in_claim)

    def estimate(m: str, level: float) -> Estimate:
        for sets, name in ((x_sets, comparison.x), (ref_sets, ref_name)):
            if m not in sets[0].columns:
                raise ValueError(f"the per-image table of {name} has no {m} column")
        x = np.stack([s[m].to_numpy(float) for s in x_sets])
        ref = np.stack([s[m].to_numpy(float) for s in ref_sets])
        if comparison.paired:
            return paired_estimate(ref, x, x_clusters, level)
        return unpaired_estimate(x, x_clusters, ref, ref_clusters, level)

    claimed = comparison.claimed_sign(metric)
    main = estimate(metric, confidence)
    against = decide(estimate(metric, against_confidence), claimed) if comparisons_in_claim > 1 else \
        decide(main, claimed)
    rows = (_row_mean(f"{comparison.x} ({comparison.condition})",
                      np.stack([s[metric].to_numpy(float) for s in x_sets]), x_clusters),
            _row_mean(f"{ref_name} ({ref_condition})",
                      np.stack([s[metric].to_numpy(float) for s in ref_sets]), ref_clusters))
    return ComparisonResult(comparison, metric, main, decide(main, claimed), against, against_confidence,
                            tuple(seeds), rows, {m: estimate(m, confidence) for m in secondary}, left_out)


def evaluate_claims(
    claims: Sequence[Claim], tables: Mapping[str, Row], cap_m: float, metric: str = "abs_rel",
    secondary: Sequence[str] = ("a1",), confidence: float = 0.95, clusters: Mapping[str, Hashable] | None = None,
) -> list[ClaimResult]:
    """Every claim whose rows were all run gets a verdict (:func:`verdict.combine` of its comparisons); the others
    are returned with ``missing`` set and the verdict ``not run``."""
    out = []
    for claim in claims:
        needed = sorted({n for c in claim.comparisons for n in (c.x, c.y) if n})
        missing = tuple(n for n in needed if n not in tables)
        if missing:
            out.append(ClaimResult(claim, NOT_RUN, (), missing))
            continue
        results = tuple(compare_one(c, tables, cap_m, metric, secondary, confidence, clusters,
                                    comparisons_in_claim=len(claim.comparisons)) for c in claim.comparisons)
        verdict = combine([r.verdict for r in results], [r.against for r in results])
        out.append(ClaimResult(claim, verdict, results, ()))
    return out


def _where(condition: str) -> str:
    """A condition in a claim's text: a translated one says what its frames are."""
    if is_translated(condition):
        return f"{rendered_key(condition)} (day test frames translated by the GAN, day GT)"
    return condition


def _rendered_claims(cond: str, day: str, others: Sequence[str]) -> list[Claim]:
    """The paper's claims at one challenging test condition (its recorded or rendered frames)."""
    return [
        Claim(f"day_trained_loses_{cond}", f"A day-trained model loses accuracy at {cond}",
              (Comparison("md2_day", cond, than=day),)),
        _translations_claim(cond, "Training on CycleGAN translations recovers part of it at"),
        Claim(f"test_time_translation_helps_{cond}",
              f"Translating {cond} test images to day recovers part of it (Monodepth2 + CycleGAN, Table 1)",
              (Comparison("md2_cyclegan", cond, y="md2_day"),)),
        Claim(f"full_beats_test_time_translation_{cond}",
              f"Full beats the day model on test images translated to day at {cond} (Table 1)",
              (Comparison("full", cond, y="md2_cyclegan"),)),
        *_module_claims(cond, others),
    ]


def _translations_claim(cond: str, text: str) -> Claim:
    return Claim(f"translations_help_{cond}", f"{text} {_where(cond)}", (Comparison("baseline", cond, y="md2_day"),))


def _module_claims(cond: str, others: Sequence[str]) -> list[Claim]:
    """L_sd, GCPA and Full at ``cond`` (a rendered or a translated condition)."""
    where = _where(cond)
    return [
        Claim(f"sd_helps_{cond}", f"L_sd helps at {where}", (Comparison("with_sd", cond, y="baseline"),)),
        Claim(f"gcpa_helps_{cond}", f"GCPA helps at {where}", (Comparison("with_gcpa", cond, y="baseline"),)),
        Claim(f"full_best_{cond}", f"Full is the best model at {where}",
              tuple(Comparison("full", cond, y=r) for r in others) or (Comparison("full", cond, y="baseline"),)),
    ]


def transfer_gap_claims(rendered: str, rows: Sequence[str]) -> list[Claim]:
    """Per row, "the ``rendered`` test frames are harder than the day test frames translated to it": the row's
    abs_rel on ``rendered`` minus on ``translated_key(rendered)``, an unpaired difference (two image sets of one
    row: the challenging frames and the day frames, each with its own clusters) decided by the verdict rule. A
    gap that holds says the translated day frames are easier for the row than the test set's own frames of that
    condition, so a module's effect on the translated frames need not carry over to them; being two frame sets,
    the gap holds the GAN's gap to the condition and whatever else differs between them (places, traffic, GT)."""
    translated = translated_key(rendered)
    return [Claim(f"transfer_gap_{rendered}_{row}",
                  f"{row}: the {rendered} test frames are harder than the day test frames translated to {rendered} "
                  "(transfer gap)", (Comparison(row, rendered, than=translated),)) for row in rows]


def paper_claims(challenging: Sequence[str], day: str, roles: Sequence[str] = ROLES) -> list[Claim]:
    """The paper's depth claims (abstract, §4.3-4.4) for each challenging condition, over the roles of
    :data:`ROLES`. ``Full is the best`` compares ``full`` with every other trained row in ``roles`` (the rows
    that were run; the test-time translation row has its own claim); the other claims need their two roles
    and are reported ``not run`` without them.

    A translated condition in ``challenging`` (``night_translated``: the day test frames translated by the GAN,
    ``eval.translated_day_test``) gets the claims on the model's modules (translations, L_sd, GCPA, Full; not the
    day-trained or test-time translation rows' own claims) and, when its rendered condition is in
    ``challenging`` too, :func:`transfer_gap_claims` for every row in ``roles`` but the test-time translation
    one (whose rendered frames are translated to day first)."""
    others = [r for r in ROLES if r not in ("full", "md2_cyclegan") and r in roles]
    gap_rows = [r for r in ROLES if r != "md2_cyclegan" and r in roles]
    claims = []
    for cond in challenging:
        if not is_translated(cond):
            claims += _rendered_claims(cond, day, others)
            continue
        claims += [_translations_claim(cond, "Training on CycleGAN translations helps at"),
                   *_module_claims(cond, others)]
        if rendered_key(cond) in challenging:
            claims += transfer_gap_claims(rendered_key(cond), gap_rows)
    return claims
