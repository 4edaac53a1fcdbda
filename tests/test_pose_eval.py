"""Pose metrics: hand-made trajectories with known errors and snippet ATE, and the test-chain rule."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from pipeline.evaluation.pose_eval import pose_test_chains as chains_of
from pipeline.evaluation.pose_eval import step_correlation
from pipeline.geometry.pose_errors import (
    pose_errors,
    scale_translation,
    snippet_ate,
    snippet_positions,
    translation_alignment,
)


def _pose(yaw_deg=0.0, t=(0.0, 0.0, 0.0)) -> torch.Tensor:
    a = math.radians(yaw_deg)
    m = torch.eye(4, dtype=torch.float64)
    m[0, 0], m[0, 1], m[1, 0], m[1, 1] = math.cos(a), -math.sin(a), math.sin(a), math.cos(a)
    m[:3, 3] = torch.tensor(t, dtype=torch.float64)
    return m


def test_pose_errors_known_answers():
    gt = torch.stack([_pose(0, (0, 0, -1.0)), _pose(0, (0, 0, -2.0))])
    assert all(float(v.abs().max()) < 1e-12 for k, v in pose_errors(gt, gt).items()
               if k in ("translation_error_m", "translation_error_pct", "rotation_error_deg"))
    double = gt.clone()
    double[:, :3, 3] *= 2
    e = pose_errors(double, gt)
    assert e["translation_ratio"].tolist() == pytest.approx([2.0, 2.0])
    assert e["translation_error_m"].tolist() == pytest.approx([1.0, 2.0])
    assert e["translation_error_pct"].tolist() == pytest.approx([100.0, 100.0])
    assert e["translation_cosine"].tolist() == pytest.approx([1.0, 1.0])
    sideways = torch.stack([_pose(10, (1.0, 0, 0)), _pose(-3, (0, 0, 2.0))])
    e = pose_errors(sideways, gt)
    assert e["rotation_error_deg"].tolist() == pytest.approx([10.0, 3.0])
    assert e["translation_cosine"].tolist() == pytest.approx([0.0, -1.0])
    assert e["translation_error_m"].tolist() == pytest.approx([math.sqrt(2.0), 4.0])
    still = pose_errors(gt, torch.stack([_pose(), _pose()]))  # a standing vehicle: no percentage, no ratio
    assert torch.isnan(still["translation_error_pct"]).all() and torch.isnan(still["translation_ratio"]).all()


def _forward_chain(steps: list[tuple[float, float, float]]) -> torch.Tensor:
    """T_{k+1}_k of a camera whose position in the first frame moves by `steps` (no rotation)."""
    world = [torch.eye(4, dtype=torch.float64)]
    for s in steps:
        nxt = world[-1].clone()
        nxt[:3, 3] += torch.tensor(s, dtype=torch.float64)
        world.append(nxt)
    return torch.stack([torch.linalg.inv(b) @ a for a, b in zip(world[:-1], world[1:])])


def test_translation_alignment_recovers_a_global_scale_and_keeps_relative_errors():
    gt = torch.stack([_pose(1, (0, 0, -1.0)), _pose(0, (0, 0, -2.0)), _pose(-1, (0.1, 0, -0.5))])
    # a scale-free model: the right motion in units 4x smaller -> scale 4, no error once aligned
    pred = scale_translation(gt, 0.25)
    assert translation_alignment(pred, gt) == pytest.approx(4.0)
    assert pose_errors(scale_translation(pred, 4.0), gt)["translation_error_m"].max() < 1e-12
    assert torch.equal(scale_translation(pred, 4.0)[:, :3, :3], gt[:, :3, :3])
    # hand-computed: steps 1 and 2 m predicted as 1 and 1 units -> s = (1 + 2) / (1 + 1) = 1.5; aligned
    # errors |1.5 - 1| = 0.5 (50 %) and |1.5 - 2| = 0.5 (25 %)
    gt2 = torch.stack([_pose(0, (0, 0, -1.0)), _pose(0, (0, 0, -2.0))])
    pred2 = torch.stack([_pose(0, (0, 0, -1.0)), _pose(0, (0, 0, -1.0))])
    s = translation_alignment(pred2, gt2)
    assert s == pytest.approx(1.5)
    e = pose_errors(scale_translation(pred2, s), gt2)
    assert e["translation_error_pct"].tolist() == pytest.approx([50.0, 25.0])
    assert translation_alignment(scale_translation(pred2, 0.0), gt2) == 0.0


def test_snippet_positions_follow_the_camera():
    rel = _forward_chain([(0, 0, 1.0)] * 4)
    assert np.allclose(snippet_positions(rel).numpy(), [[0, 0, k] for k in range(5)])


def test_snippet_ate_is_zero_up_to_scale_and_matches_the_hand_computed_value():
    gt = _forward_chain([(0, 0, 1.0)] * 4)
    half = _forward_chain([(0, 0, 0.5)] * 4)
    assert snippet_ate(half, gt) == pytest.approx(0.0, abs=1e-12)  # scale-aligned
    # prediction wobbles sideways: positions x = 0, 0.1, 0, -0.1, 0 with the true z
    wobble = _forward_chain([(0.1, 0, 1.0), (-0.1, 0, 1.0), (-0.1, 0, 1.0), (0.1, 0, 1.0)])
    s = 30.0 / 30.02  # sum(gt . pred) / sum(pred^2)
    expected = math.sqrt((s - 1) ** 2 * 30.0 + s**2 * 0.02) / 5
    assert snippet_ate(wobble, gt) == pytest.approx(expected, rel=1e-9)


def test_test_chains_split_at_gaps_and_keep_conditions_apart():
    rows = []
    for t in range(6):  # RobotCar-like: 6 consecutive frames at 16 Hz
        rows.append(("run", "day-clear", "test", 1_000_000 + t * 62_500))
    for k in range(2):  # nuScenes-like: keyframe triples 0.5 s apart
        for d in (-83_333, 0, 83_333):
            rows.append(("scene", "night", "test", 5_000_000 + k * 500_000 + d))
    rows.append(("run", "day-clear", "train", 9_000_000))
    df = pd.DataFrame(rows, columns=["sequence", "condition", "split", "timestamp_us"]).sample(frac=1, random_state=0)
    chains = chains_of(df)
    assert sorted(len(c) for c in chains["day-clear"]) == [6]
    assert sorted(len(c) for c in chains["night"]) == [3, 3]
    for cond, cs in chains.items():
        for c in cs:
            times = df.iloc[c]["timestamp_us"].to_numpy()
            assert np.all(np.diff(times) > 0) and set(df.iloc[c]["condition"]) == {cond}


def test_step_correlation_tells_a_speedometer_from_a_constant_step():
    gt = torch.stack([_pose(0, (0, 0, -s)) for s in (0.5, 0.7, 0.9, 1.1)])
    assert step_correlation(scale_translation(gt, 0.3), gt) == pytest.approx(1.0)
    constant = torch.stack([_pose(0, (0, 0, -0.8))] * 4)
    assert step_correlation(constant, gt) is None  # no variation in the prediction
    backwards = torch.stack([_pose(0, (0, 0, -s)) for s in (1.1, 0.9, 0.7, 0.5)])
    assert step_correlation(backwards, gt) == pytest.approx(-1.0)
    assert step_correlation(gt[:2], gt[:2]) is None


def test_test_frames_without_a_pose_are_left_out_of_the_chains():
    """ADDS's released test frames carry no pose (T_world_cam null): they cannot be scored."""
    eye = list(np.eye(4).reshape(16))
    rows = [("run", "day-clear", "test", 1_000_000 + t * 62_500, eye) for t in range(4)]
    rows += [("run", "day-clear", "test", 30_525 + k, None) for k in range(3)]
    df = pd.DataFrame(rows, columns=["sequence", "condition", "split", "timestamp_us", "T_world_cam"])
    chains = chains_of(df)
    assert [len(c) for c in chains["day-clear"]] == [4]
    assert all(df.iloc[c]["T_world_cam"].notna().all() for c in chains["day-clear"])
