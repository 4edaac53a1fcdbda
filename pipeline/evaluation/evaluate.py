"""Scoring a depth model (or precomputed predictions) on the extracted test frames, plus two baselines.

:func:`run_evaluation` loads the model, predicts each test frame batch by batch and hands the predictions to
:func:`evaluate_predictions`, which also takes precomputed depth (e.g. the GT itself as an oracle).

Result layout (:class:`EvaluationResult`): ``metrics[condition][f"{int(cap)}m"][metric]`` = the mean over
the images of that condition with at least one valid pixel at that cap (the published convention:
mean of per-image values), and ``metrics[condition]["counts"]`` = frames, test targets without GT, and per
cap the images and pixels scored and the median-ratio statistics; ``metrics[condition]["ci"][cap][metric]``
= ``[low, high]``, the ``eval.confidence`` percentile-bootstrap interval of that mean over the images
(:mod:`pipeline.evaluation.bootstrap`; seeded by ``eval.bootstrap_seed``, the condition and the cap, so
the model and the baselines are resampled over the same images). Condition keys: ``pipeline.evaluation.
testset.CONDITION_KEYS`` (RobotCar ``day`` / ``night``, nuScenes ``day-clear`` / ``night`` / ``day-rain``), and with
``eval.translated_day_test`` the translated day frames beside each challenging one (``night_translated``, ...:
:mod:`pipeline.evaluation.translated`; scored like any condition, against the day frames' GT). Within a test set a
frame is identified by its ``key`` (``testset.EvalFrame.key``: a translated frame keeps its day frame's id);
predictions are ``(key, depth)`` pairs and the per-image rows give the frame id and the condition.

Baselines (same layout, always median-scaled: they have no scale of their own):

- ``flat``: a constant depth map; after the ratio it predicts each image's median GT depth everywhere.
- ``mean_depth``: a dataset prior of depth (:mod:`pipeline.data.depth_prior`): each pixel gets the mean
  GT depth, over the test images of the OTHER clusters of the same condition, of its square cell of
  ``eval.prior_cell_px`` pixels (at GT resolution; a cell where those images have no GT point takes the
  mean of the smallest coarser cell that has some, up to the pooled mean). A cluster is a scene
  (nuScenes) or a stretch of ``eval.cluster_stretch_m`` of a run (RobotCar), :mod:`pipeline.evaluation.
  clusters`: neighbouring frames of a drive are near-copies, so leaving only the image itself out would
  flatter the prior, and the cells keep sparse lidar GT (nuScenes) from starving a per-pixel mean. Our
  extraction has no GT for training frames on the real datasets (only test GT is built or released), so
  this is a leave-one-cluster-out test-set prior, not a training-set prior. A condition of one cluster
  has no other cluster: its images are not scored by this baseline (metrics None, 0 images). How it was
  estimated is recorded under ``baselines["mean_depth"]["estimate"]``: ``cell_px``, ``cluster_unit`` and
  ``clusters`` (per condition).

GCPA models also get ``prompt`` (:mod:`pipeline.evaluation.prompt_eval`): the prompt module's selection
figures per condition, recorded while the test images go through the net (the predictions are the same
with or without), and how far each condition's prompt mix is from the day images'. A net without GCPA (the
baseline decoder, PGM+PIM, Monodepth2 weights) gets none ({}).

Also: abs_rel per GT-distance bin (``eval.bins_m``) at the largest cap, pixel-pooled within a bin; one row
per (image, cap) for the model; and a few (input, prediction, GT) samples per condition, evenly spaced
over the condition's frames, for the qualitative figure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Hashable, Iterable, Iterator, Mapping, Optional

import numpy as np
import torch

from pipeline.config.evaluation import EvalConfig
from pipeline.data.depth_prior import ClusterCellSums
from pipeline.data.errors import DataError
from pipeline.data.images import read_rgb
from pipeline.evaluation.bootstrap import mean_intervals
from pipeline.evaluation.clusters import cluster_unit, read_frame_clusters
from pipeline.evaluation.inference import (
    load_depth_model,
    load_image,
    predict_disparity,
    to_gt_resolution,
)
from pipeline.evaluation.metrics import (
    METRIC_NAMES,
    Selection,
    binned_abs_rel_sums,
    mean_metrics,
    ratio_summary,
    scored,
)
from pipeline.evaluation.pose_eval import evaluate_pose, load_pose_model
from pipeline.evaluation.prompt_eval import PromptEvaluation
from pipeline.evaluation.protocols import Protocol, get_protocol, select_pixels
from pipeline.evaluation.test_time import apply_test_time_translation
from pipeline.evaluation.testset import EvalFrame, TestSet, load_gt, read_test_set
from pipeline.evaluation.translated import add_translated_conditions, translated_note
from pipeline.models.prompt_diagnostics import recording
from pipeline.utils.device import resolve_device
from pipeline.utils.hashing import stable_seed

BASELINES = ("flat", "mean_depth")
#: depth of the flat baseline before median scaling (any positive constant gives the same metrics)
FLAT_DEPTH_M = 1.0
#: baselines carry no scale of their own
BASELINE_SCALING = "median"
#: relative aspect-ratio change between test image and network input worth a note in the report
ASPECT_TOLERANCE = 1e-3


def cap_key(cap: float) -> str:
    """Metrics key of a cap: 60.0 -> ``"60m"``."""
    return f"{int(cap)}m"


@dataclass(frozen=True)
class QualitativeSample:
    frame_id: str
    condition: str
    image: np.ndarray  # uint8 (H, W, 3) extracted input image
    pred: np.ndarray  # predicted depth at GT resolution, times the ratio of the largest cap
    gt: np.ndarray  # GT depth at evaluation resolution (0 = none)


@dataclass
class EvaluationResult:
    dataset: str
    protocol: str
    scaling: str
    caps: tuple[float, ...]
    conditions: tuple[str, ...]
    metrics: dict  # {condition: {"40m": {metric: value}, ..., "counts": {...}}}
    baselines: dict  # {"flat": <same layout>, "mean_depth": <same layout>} (mean_depth only when enabled)
    bins: list[dict]  # condition, bin_low, bin_high, abs_rel, pixels (largest cap, model)
    per_image: list[dict]  # frame_id, condition, cap_m, metrics, ratio, valid_pixels, cluster (model)
    samples: list[QualitativeSample]
    model: dict = field(default_factory=dict)  # model meta (pipeline.evaluation.inference.load_depth_model)
    notes: list[str] = field(default_factory=list)
    pose: dict = field(default_factory=dict)  # {condition: pose metrics} of a learned pose net (pose_eval.py)
    intervals: dict = field(default_factory=dict)  # how the "ci" blocks were drawn: confidence, resamples, seed
    # {condition: {target, images, checkpoint_sha256}} when the test images were translated to day (test_time.py)
    test_time_translation: dict = field(default_factory=dict)
    # GCPA's prompt figures per condition and the mix distances (prompt_eval.py); {} without a GCPA module
    prompt: dict = field(default_factory=dict)
    # {translated key: {rendered, target, images, checkpoint_sha256}} of the translated day frames (translated.py)
    translated_day_test: dict = field(default_factory=dict)


class MeanDepthPrior:
    """Per condition, the cell sums of the test GT per cluster: the leave-one-cluster-out mean-depth baseline."""

    def __init__(self, shape: tuple[int, int], conditions: Iterable[str], cell_px: int) -> None:
        self.cell_px = cell_px
        self.cells = {c: ClusterCellSums(shape, cell_px) for c in conditions}

    def add(self, condition: str, cluster: Hashable, gt: np.ndarray) -> None:
        self.cells[condition].add(cluster, gt)

    @classmethod
    def from_test_set(cls, test_set: TestSet, clusters: Mapping[str, Hashable], cell_px: int) -> "MeanDepthPrior":
        """One pass over the GT of every test frame; ``clusters``: frame id -> cluster label."""
        missing = [f.frame_id for f in test_set.frames if f.frame_id not in clusters]
        if missing:
            raise ValueError(f"no cluster label for {len(missing)} test frame(s), e.g. {missing[:3]}")
        w, h = test_set.gt_size
        prior = cls((h, w), test_set.conditions, cell_px)
        for frame in test_set.frames:
            prior.add(frame.condition, clusters[frame.frame_id], load_gt(frame, test_set))
        return prior

    def leave_out(self, condition: str, cluster: Hashable) -> Optional[np.ndarray]:
        """The prior map of an image of ``cluster``: cell means of the other clusters of ``condition`` (None
        when they hold no GT point, e.g. the condition has one cluster)."""
        return self.cells[condition].leave_out(cluster)

    def clusters(self) -> dict[str, int]:
        """Clusters per condition."""
        return {c: len(cells.clusters) for c, cells in self.cells.items()}


def sample_indices(count: int, per_condition: int) -> list[int]:
    """``per_condition`` indices evenly spaced over ``count`` frames (first and last included), unique."""
    if count == 0 or per_condition == 0:
        return []
    return sorted({int(round(i)) for i in np.linspace(0, count - 1, min(per_condition, count))})


def _sample_keys(test_set: TestSet, per_condition: int) -> set[str]:
    keys = set()
    for condition in test_set.conditions:
        frames = test_set.of(condition)
        keys.update(frames[i].key for i in sample_indices(len(frames), per_condition))
    return keys


class _Accumulator:
    """Per-image results of one method, grouped by condition and cap."""

    def __init__(self, conditions: Iterable[str], caps: tuple[float, ...], cfg: EvalConfig) -> None:
        self.rows = {c: {cap_key(cap): [] for cap in caps} for c in conditions}
        self.cfg = cfg

    def add(self, condition: str, cap: float, selection: Optional[Selection]) -> Optional[dict]:
        row = None if selection is None else scored(selection)
        self.rows[condition][cap_key(cap)].append(row)
        return row

    def summary(self, test_set: TestSet) -> dict:
        out = {}
        for condition, by_cap in self.rows.items():
            counts: dict = {"frames": len(test_set.of(condition)), "no_gt": test_set.no_gt.get(condition, 0)}
            block: dict = {}
            for key, rows in by_cap.items():
                valid = [r for r in rows if r is not None]
                block[key] = mean_metrics(valid)
                # the same seed for every method of a (condition, cap): its resamples are the same images
                block.setdefault("ci", {})[key] = mean_intervals(
                    valid, METRIC_NAMES, self.cfg.confidence, self.cfg.bootstrap_resamples,
                    stable_seed(self.cfg.bootstrap_seed, "depth", condition, key))
                counts[key] = {"images": len(valid), "pixels": int(sum(r["valid_pixels"] for r in valid)),
                               **ratio_summary([r["ratio"] for r in valid])}
            block["counts"] = counts
            out[condition] = block
        return out


def evaluate_predictions(
    test_set: TestSet,
    predictions: Iterable[tuple[str, np.ndarray]],
    cfg: EvalConfig,
    protocol: Protocol | str,
    progress: bool = False,
    clusters: Optional[Mapping[str, Hashable]] = None,
) -> EvaluationResult:
    """Score ``(frame key, depth at GT resolution)`` pairs (any order, each test frame exactly once; the key is
    the frame id but for translated frames, ``testset.EvalFrame.key``).

    ``clusters`` (frame id -> cluster label, :func:`pipeline.evaluation.clusters.read_frame_clusters`) is
    needed for the mean-depth baseline (``eval.mean_depth_baseline``); it also labels each per-image row
    (``cluster``, which the verdicts of ``claims.py`` / ``report --baseline`` read)."""
    if isinstance(protocol, str):
        protocol = get_protocol(protocol, test_set.dataset)
    protocol.check_crop(test_set.crop)
    caps = cfg.caps_of(test_set.dataset)
    largest = caps[-1]
    by_key = {f.key: f for f in test_set.frames}
    model = _Accumulator(test_set.conditions, caps, cfg)
    baselines = {name: _Accumulator(test_set.conditions, caps, cfg) for name in BASELINES
                 if name != "mean_depth" or cfg.mean_depth_baseline}
    prior = None
    if "mean_depth" in baselines:
        if clusters is None:
            raise ValueError("the mean-depth baseline needs the test frames' clusters (eval.mean_depth_baseline)")
        prior = MeanDepthPrior.from_test_set(test_set, clusters, cfg.prior_cell_px)
    n_bins = len(cfg.bins_m) - 1
    bin_sums = {c: np.zeros(n_bins) for c in test_set.conditions}
    bin_counts = {c: np.zeros(n_bins, dtype=np.int64) for c in test_set.conditions}
    wanted = _sample_keys(test_set, cfg.qualitative_per_condition)
    samples: dict[str, QualitativeSample] = {}
    per_image: list[dict] = []
    seen: set[str] = set()

    from tqdm import tqdm

    bar = tqdm(total=len(by_key), desc=f"evaluate {test_set.dataset}", unit="img", disable=not progress,
               dynamic_ncols=True)
    try:
        for key, pred in predictions:
            if key not in by_key:
                raise ValueError(f"prediction for frame {key!r}, which is not a test frame with GT")
            if key in seen:
                raise ValueError(f"two predictions for frame {key!r}")
            seen.add(key)
            frame = by_key[key]
            frame_id = frame.frame_id
            gt = load_gt(frame, test_set)
            pred = np.asarray(pred)
            if pred.shape != gt.shape:
                raise ValueError(f"frame {key}: prediction {pred.shape} is not at the GT resolution {gt.shape}")
            ratio_largest = 1.0
            for cap in caps:
                selection = select_pixels(gt, pred, protocol, cap, cfg.scaling)
                row = model.add(frame.condition, cap, selection)
                if row is not None:
                    per_image.append({"frame_id": frame_id, "condition": frame.condition, "cap_m": cap,
                                      **{k: row[k] for k in (*METRIC_NAMES, "ratio", "valid_pixels")},
                                      "cluster": None if clusters is None else clusters.get(frame_id)})
                if cap == largest and selection is not None:
                    ratio_largest = selection.ratio
                    sums, counts = binned_abs_rel_sums(selection.gt, selection.pred, cfg.bins_m)
                    bin_sums[frame.condition] += sums
                    bin_counts[frame.condition] += counts
            _score_baselines(baselines, prior, clusters, frame, gt, protocol, caps)
            if key in wanted:
                samples[key] = QualitativeSample(frame_id, frame.condition, read_rgb(frame.image),
                                                 (pred * ratio_largest).astype(np.float32), gt)
            bar.update(1)
    finally:
        bar.close()
    missing = [k for k in by_key if k not in seen]
    if missing:
        raise ValueError(f"no prediction for {len(missing)} test frame(s), e.g. {missing[:3]}")
    bins = [
        {"condition": c, "bin_low": float(lo), "bin_high": float(hi),
         "abs_rel": float(bin_sums[c][i] / bin_counts[c][i]) if bin_counts[c][i] else None,
         "pixels": int(bin_counts[c][i])}
        for c in test_set.conditions
        for i, (lo, hi) in enumerate(zip(cfg.bins_m[:-1], cfg.bins_m[1:]))
    ]
    order = {(f.frame_id, f.condition): i for i, f in enumerate(test_set.frames)}
    baseline_blocks = {name: acc.summary(test_set) for name, acc in baselines.items()}
    if prior is not None:
        baseline_blocks["mean_depth"]["estimate"] = prior_estimate(prior, test_set.dataset, cfg)
    return EvaluationResult(
        dataset=test_set.dataset, protocol=protocol.name, scaling=cfg.scaling, caps=caps,
        conditions=test_set.conditions, metrics=model.summary(test_set),
        baselines=baseline_blocks, bins=bins,
        per_image=sorted(per_image, key=lambda r: (order[r["frame_id"], r["condition"]], r["cap_m"])),
        intervals={"method": "percentile bootstrap over test images", "confidence": cfg.confidence,
                   "resamples": cfg.bootstrap_resamples, "seed": cfg.bootstrap_seed},
        samples=[samples[f.key] for f in test_set.frames if f.key in samples],
        notes=[] if protocol.crop_matches(test_set.crop) else [
            f"frames use the crop {list(test_set.crop)}, not {protocol.name}'s {list(protocol.crop)}: the order "
            "of operations is the protocol's, the field of view is not"],
    )


def prior_estimate(prior: MeanDepthPrior, dataset: str, cfg: EvalConfig) -> dict:
    """How the mean-depth baseline was estimated (``baselines.mean_depth.estimate`` of the metrics)."""
    return {"method": "mean GT depth per cell over the test images of the other clusters of the same condition "
                      "(empty cells: smallest coarser cell with GT), median-scaled",
            "cell_px": prior.cell_px,
            "cluster_unit": cluster_unit(dataset, cfg.cluster_stretch_m, cfg.cluster_fallback_frames),
            "clusters": prior.clusters()}


def _score_baselines(baselines: dict, prior: Optional[MeanDepthPrior], clusters: Optional[Mapping[str, Hashable]],
                     frame: EvalFrame, gt: np.ndarray, protocol: Protocol, caps: tuple[float, ...]) -> None:
    maps: dict[str, Optional[np.ndarray]] = {"flat": np.full(gt.shape, FLAT_DEPTH_M)}
    if prior is not None:
        maps["mean_depth"] = prior.leave_out(frame.condition, clusters[frame.frame_id])
    for name, depth in maps.items():
        for cap in caps:  # no prior (no other cluster): the image is not scored by that baseline
            selection = None if depth is None else select_pixels(gt, depth, protocol, cap, BASELINE_SCALING)
            baselines[name].add(frame.condition, cap, selection)


def predict_test_set(net: torch.nn.Module, meta: dict, test_set: TestSet, resize: str,
                     batch_size: int, prompts: Optional[PromptEvaluation] = None) -> Iterator[tuple[str, np.ndarray]]:
    """``(frame key, depth at GT resolution)`` for every test frame, ``batch_size`` images per forward pass;
    ``prompts`` (the net's GCPA being recorded) takes each batch's prompt figures."""
    frames = test_set.frames
    size = tuple(meta["size"])
    for start in range(0, len(frames), batch_size):
        batch = frames[start:start + batch_size]
        images = torch.from_numpy(np.stack([load_image(f.image, size) for f in batch]))
        disparity = predict_disparity(net, images, meta["min_depth"], meta["max_depth"])
        if prompts is not None:
            prompts.add_batch([f.frame_id for f in batch], [f.condition for f in batch])
        for frame, disp in zip(batch, disparity):
            yield frame.key, to_gt_resolution(disp, test_set.gt_size, resize)


def _model_notes(meta: dict, test_set: TestSet) -> list[str]:
    notes = []
    w, h = meta["size"]
    iw, ih = test_set.image_size
    if (w, h) != (iw, ih):
        notes.append(f"test images ({iw}x{ih}) resized to the network input {w}x{h} (INTER_AREA)")
        if abs((w / h) / (iw / ih) - 1.0) > ASPECT_TOLERANCE:
            notes.append(f"aspect ratio changes from {iw / ih:.3f} to {w / h:.3f}: the model sees stretched images")
    if meta.get("dataset") not in (None, test_set.dataset):
        notes.append(f"the model was trained on {meta['dataset']}, evaluated on {test_set.dataset}")
    return notes


def run_evaluation(
    model_path: str | Path,
    frames_dir: str | Path,
    dataset: str,
    cfg: EvalConfig,
    device: Optional[str] = "cpu",
    progress: bool = True,
    log: Callable[[str], None] = lambda _: None,
    test_time_dir: Optional[str | Path] = None,
    translated_dir: Optional[str | Path] = None,
) -> EvaluationResult:
    """Evaluate the model at ``model_path`` (``model.pt`` or a Monodepth2 folder) on ``frames_dir``'s test frames.

    With ``cfg.test_time_translation`` the challenging conditions' test images are read from their day
    translations under ``test_time_dir`` (:mod:`pipeline.evaluation.test_time`); with ``cfg.translated_day_test``
    the day test frames translated to each challenging condition, under ``translated_dir``, are scored too
    (:mod:`pipeline.evaluation.translated`)."""
    protocol = get_protocol(cfg.protocol_of(dataset), dataset)
    test_set = read_test_set(frames_dir, dataset)
    protocol.check_crop(test_set.crop)
    translated: dict = {}
    if cfg.test_time_translation:
        if test_time_dir is None:
            raise DataError("eval.test_time_translation is true but no folder of test-time translations was given "
                            "(evaluate --test-time-translations data/translated/test-time/DATASET)")
        test_set, translated = apply_test_time_translation(test_set, frames_dir, test_time_dir)
    day_translated: dict = {}
    if cfg.translated_day_test:
        if translated_dir is None:
            raise DataError("eval.translated_day_test is true but no folder of translated day test frames was given "
                            "(evaluate --translated-day-test data/translated/day-test/DATASET)")
        test_set, day_translated = add_translated_conditions(test_set, frames_dir, translated_dir)
    net, meta = load_depth_model(model_path)
    net = net.to(resolve_device(device))
    log(f"{len(test_set.frames)} test frames ({', '.join(f'{c}: {len(test_set.of(c))}' for c in test_set.conditions)})"
        f", protocol {protocol.name}, scaling {cfg.scaling}, model {meta['kind']} {meta['size'][0]}x{meta['size'][1]}")
    clusters = read_frame_clusters(frames_dir, cfg.cluster_stretch_m, cfg.cluster_fallback_frames)
    with recording(net) as recorder:  # a GCPA net's prompt figures, taken batch by batch (none otherwise)
        prompts = None if recorder is None else PromptEvaluation(recorder, test_set.conditions)
        predictions = predict_test_set(net, meta, test_set, protocol.resize, cfg.batch_size, prompts)
        result = evaluate_predictions(test_set, predictions, cfg, protocol, progress=progress, clusters=clusters)
    result.prompt = prompts.summary(cfg, clusters) if prompts is not None else {}
    result.model = meta
    result.notes = _model_notes(meta, test_set) + result.notes + [
        f"test-set size differs from the published one: {w}" for w in test_set.count_warnings]
    result.test_time_translation = translated
    if translated:
        result.notes.insert(0, "test-time translation (Table 1's Monodepth2 + CycleGAN): " + "; ".join(
            f"{c} test images translated to day by the {v['target']} GAN's G_B ({v['images']} images)"
            for c, v in translated.items()) + "; day images and GT unchanged")
    result.translated_day_test = day_translated
    if day_translated:
        result.notes.insert(0, translated_note(day_translated, dataset))
    pose_model = load_pose_model(model_path)
    if pose_model is not None:
        result.pose = evaluate_pose(pose_model[0], pose_model[1], frames_dir, dataset, next(net.parameters()).device,
                                    intervals=(cfg.confidence, cfg.bootstrap_resamples, cfg.bootstrap_seed))
        log(f"pose net scored on {sum(r['pairs'] for r in result.pose.values())} test pairs")
    return result
