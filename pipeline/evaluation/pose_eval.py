"""Scoring a learned pose network on the test sequences against the dataset's poses.

Test chains: the test-split frames of a condition (targets and their neighbours), per sequence in time
order, cut wherever two frames are more than ``CHAIN_GAP_FACTOR`` times the sequence's shortest frame
interval apart (RobotCar: the consecutive test chunk; nuScenes: each keyframe with its previous and next
CAM_FRONT sweep). For each consecutive pair (a, b) the network sees (a, b), as in training for a target a
and a later source b, and predicts ``T_b_a``; the reference is ``inv(T_world_b) @ T_world_a`` from the
extracted ``T_world_cam`` (RobotCar INS/VO as extracted, nuScenes ego poses).

Per condition (:mod:`pipeline.geometry.pose_errors`): mean translation error (model units and % of the
step), rotation error (degrees), predicted / true translation ratio, direction cosine, and Monodepth2's
snippet ATE (``evaluate_pose.py``: 5-frame snippets, each scale-aligned): mean and std over all snippets
of ``ATE_SNIPPET_FRAMES`` consecutive frames; chains shorter than that (nuScenes' 3-frame chains) are
scored with their own length, recorded as ``ate_snippet_frames``.

A model trained without a metric signal (median-scaled, no velocity) predicts translations in its own
units, so the raw errors above compare units, not motion. Every condition therefore also gets
``alignment_scale`` (one least-squares factor over all its pairs, :func:`translation_alignment`) and the
translation errors of the poses rescaled by it (``aligned_translation_error_m`` / ``_pct`` /
``aligned_translation_ratio``): the figures to read for such a model. ``step_correlation`` is the Pearson
correlation of predicted and true step lengths over the pairs: near 0, the net predicts one mean step
whatever the speed (what the learned-pose runs of reports/bench_selfsup.md show), and the per-pair errors
follow the speed spread. For a metric model the raw ones are the figures, and an alignment scale near 1
confirms the metric scale.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Optional

import numpy as np
import pandas as pd
import torch

from pipeline.config import PoseConfig, build
from pipeline.data.manifest import pose_matrix, read_frames
from pipeline.evaluation.bootstrap import mean_interval
from pipeline.evaluation.inference import load_image
from pipeline.evaluation.testset import CONDITION_KEYS, FRAMES_FILE
from pipeline.geometry.pose_errors import (
    ERROR_KEYS,
    mean_errors,
    pose_errors,
    scale_translation,
    snippet_ate,
    translation_alignment,
)
from pipeline.geometry.warp import relative_pose, transformation_from_parameters
from pipeline.models.checkpoint import load_state, read_model
from pipeline.models.pose import PoseNet
from pipeline.utils.hashing import stable_seed

#: consecutive frames further apart than this times the shortest interval start a new chain
CHAIN_GAP_FACTOR = 1.5
#: Monodepth2's evaluate_pose.py snippet length
ATE_SNIPPET_FRAMES = 5
#: errors also reported after the per-condition translation alignment (module docstring)
ALIGNED_KEYS = ("translation_error_m", "translation_error_pct", "translation_ratio")
#: the shortest chain that still gives a snippet ATE (two steps)
MIN_ATE_FRAMES = 3


def load_pose_model(path: str | Path) -> Optional[tuple[PoseNet, list[int]]]:
    """``(PoseNet in eval mode, input size [W, H])`` of a PromptMono ``model.pt`` trained with a learned pose
    net; None for a GT-pose model or a Monodepth2 folder."""
    path = Path(path)
    if path.is_dir():
        return None
    state = read_model(path)
    params = state.get("params") or {}
    pose_params = params.get("pose") or {}
    if state.get("pose") is None or pose_params.get("source") == "gt":
        return None
    cfg = dataclasses.replace(build(PoseConfig, dict(pose_params), "pose"), pretrained=None)
    net = PoseNet(cfg)
    load_state(net, state["pose"], f"{path} (pose)")
    return net.eval(), [int(v) for v in state["size"]]


def pose_test_chains(frames: pd.DataFrame) -> dict[str, list[list[int]]]:
    """Condition -> chains of row positions of consecutive test frames (module docstring)."""
    test = frames[frames["split"] == "test"]
    if "T_world_cam" in test.columns:  # frames without a pose (ADDS's released test set) cannot be scored
        test = test[test["T_world_cam"].notna()]
    out: dict[str, list[list[int]]] = {}
    for (_, condition), group in test.groupby(["sequence", "condition"], sort=True):
        group = group.sort_values("timestamp_us")
        times = group["timestamp_us"].to_numpy(dtype=np.int64)
        rows = [frames.index.get_loc(i) for i in group.index]
        if len(times) < 2:
            continue
        gaps = np.diff(times)
        limit = CHAIN_GAP_FACTOR * gaps.min()
        chain = [rows[0]]
        for gap, row in zip(gaps, rows[1:]):
            if gap > limit:
                if len(chain) > 1:
                    out.setdefault(condition, []).append(chain)
                chain = []
            chain.append(row)
        if len(chain) > 1:
            out.setdefault(condition, []).append(chain)
    return out


def step_correlation(pred: torch.Tensor, gt: torch.Tensor) -> Optional[float]:
    """Pearson correlation of predicted and true step lengths ``||t||`` over a condition's pairs: does the pose
    net see how fast the car moves, or predict one mean step for every pair? None below 3 pairs or without
    variation."""
    a, b = pred[..., :3, 3].norm(dim=-1).double(), gt[..., :3, 3].norm(dim=-1).double()
    if a.numel() < 3:
        return None
    a, b = a - a.mean(), b - b.mean()
    denom = float(a.norm() * b.norm())
    return float((a * b).sum()) / denom if denom > 0 else None


def _pose_intervals(per_pair: list[dict[str, torch.Tensor]], aligned: dict[str, torch.Tensor], ates: list[float],
                    intervals: tuple[float, int, int], condition: str) -> dict[str, list[float]]:
    """Bootstrap intervals of the per-condition means (pairs of a standing vehicle left out, as in the means)."""
    confidence, resamples, seed = intervals
    series = {k: torch.cat([e[k] for e in per_pair]) for k in ERROR_KEYS}
    series |= {f"aligned_{k}": aligned[k] for k in ALIGNED_KEYS}
    out = {}
    for key, values in series.items():
        values = values[~values.isnan()].numpy()
        if values.size:
            seed_k = stable_seed(seed, "pose", condition, key)
            out[key] = mean_interval(values, confidence, resamples, seed_k).as_list()
    if ates:
        seed_ate = stable_seed(seed, "pose", condition, "ate")
        out["ate_mean"] = mean_interval(ates, confidence, resamples, seed_ate).as_list()
    return out


def _predict(net: PoseNet, images: list[np.ndarray], device: torch.device) -> torch.Tensor:
    """``T_{k+1}_k`` (N-1, 4, 4) of a chain's N images."""
    x = torch.from_numpy(np.stack(images)).to(device)
    with torch.no_grad():
        axisangle, translation = net(x[:-1], x[1:])
    return transformation_from_parameters(axisangle.float(), translation.float(), invert=False).double().cpu()


def evaluate_pose(
    net: PoseNet, size: list[int], frames_dir: str | Path, dataset: str, device: str | torch.device = "cpu",
    intervals: Optional[tuple[float, int, int]] = None,
) -> dict:
    """``{condition key: {metric: mean, ..., ate_mean, ate_std, ate_snippet_frames, pairs, snippets}}``.

    ``intervals`` = ``(confidence, resamples, seed)``: also ``ci`` = ``{metric: [low, high]}``, the percentile
    bootstrap interval of each mean over the test pairs (ATE: over the snippets). Consecutive pairs are
    strongly correlated, so these intervals are optimistic."""
    frames_dir = Path(frames_dir)
    frames, _ = read_frames(frames_dir / FRAMES_FILE)
    frames = frames.reset_index(drop=True)
    keys = CONDITION_KEYS[dataset]
    device = torch.device(device)
    net = net.to(device).eval()
    out = {}
    for condition, chains in pose_test_chains(frames).items():
        per_pair: list[dict[str, torch.Tensor]] = []
        preds, gts = [], []
        ates, snippet_len = [], None
        for chain in chains:
            rows = frames.iloc[chain]
            images = [load_image(frames_dir / p, tuple(size)) for p in rows["image"]]
            pred = _predict(net, images, device)
            t_world = torch.from_numpy(np.stack([pose_matrix(p) for p in rows["T_world_cam"]]))
            gt = relative_pose(t_world[:-1], t_world[1:]).double()
            per_pair.append(pose_errors(pred, gt))
            preds.append(pred)
            gts.append(gt)
            n = min(ATE_SNIPPET_FRAMES, len(chain))
            if n >= MIN_ATE_FRAMES:
                snippet_len = n if snippet_len is None else min(snippet_len, n)
                ates += [snippet_ate(pred[i : i + n - 1], gt[i : i + n - 1]) for i in range(len(chain) - n + 1)]
        row: dict = mean_errors(per_pair)
        steps = torch.cat([e["step_m"] for e in per_pair])
        row["step_m"] = float(steps.mean())
        pred_all, gt_all = torch.cat(preds), torch.cat(gts)
        scale = translation_alignment(pred_all, gt_all)
        aligned_pairs = pose_errors(scale_translation(pred_all, scale), gt_all)
        aligned = mean_errors([aligned_pairs])
        row["alignment_scale"] = scale
        row["step_correlation"] = step_correlation(pred_all, gt_all)
        for key in ALIGNED_KEYS:
            row[f"aligned_{key}"] = aligned[key]
        row["pairs"] = int(steps.numel())
        row["ate_mean"] = float(np.mean(ates)) if ates else None
        row["ate_std"] = float(np.std(ates)) if ates else None
        row["ate_snippet_frames"] = snippet_len
        row["snippets"] = len(ates)
        if intervals is not None:
            row["ci"] = _pose_intervals(per_pair, aligned_pairs, ates, intervals, condition)
        out[keys.get(condition, condition)] = row
    return {k: out[k] for k in keys.values() if k in out}
