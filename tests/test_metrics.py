"""Depth metrics and evaluation protocols (pipeline.evaluation.metrics / protocols), on hand-computed cases."""

from __future__ import annotations

import math
import typing

import numpy as np
import pytest

from pipeline.config import ConfigError, build
from pipeline.config.evaluation import EvalConfig, ProtocolName
from pipeline.evaluation.inference import to_gt_resolution
from pipeline.evaluation.metrics import (
    METRIC_NAMES,
    binned_abs_rel_sums,
    depth_metrics,
    mean_metrics,
    ratio_summary,
)
from pipeline.evaluation.protocols import PROTOCOLS, ProtocolError, evaluate_image, get_protocol

# ---------------------------------------------------------------------------------------------------------
# The seven metrics
# ---------------------------------------------------------------------------------------------------------


def test_metrics_of_a_hand_computed_2x2_image():
    gt = np.array([[2.0, 4.0], [5.0, 10.0]])
    pred = np.array([[1.0, 4.0], [6.0, 8.0]])
    m = depth_metrics(gt, pred, min_depth=0.1, max_depth=80.0, median_scaling=False)
    # pixel (g, p):        |g-p|  |g-p|/g  (g-p)^2/g  (g-p)^2  ln g - ln p     max(g/p, p/g)
    # (2, 1)                 1     0.5      0.5         1       ln 2           2
    # (4, 4)                 0     0        0           0       0              1
    # (5, 6)                 1     0.2      0.2         1       ln 5 - ln 6    1.2
    # (10, 8)                2     0.2      0.4         4       ln 10 - ln 8   1.25 (exactly: not < 1.25)
    assert m["abs_rel"] == pytest.approx((0.5 + 0 + 0.2 + 0.2) / 4)  # 0.225
    assert m["sq_rel"] == pytest.approx((0.5 + 0 + 0.2 + 0.4) / 4)  # 0.275
    assert m["rmse"] == pytest.approx(math.sqrt((1 + 0 + 1 + 4) / 4))  # sqrt(1.5) = 1.2247
    logs = [math.log(2), 0.0, math.log(5) - math.log(6), math.log(10) - math.log(8)]
    assert m["rmse_log"] == pytest.approx(math.sqrt(sum(v * v for v in logs) / 4))  # 0.3753
    assert m["a1"] == pytest.approx(2 / 4)  # 1 and 1.2 are < 1.25; 1.25 is not (strict)
    assert m["a2"] == pytest.approx(3 / 4)  # < 1.5625: 1, 1.2, 1.25
    assert m["a3"] == pytest.approx(3 / 4)  # < 1.953125: 2 is not
    assert m["ratio"] == 1.0 and m["valid_pixels"] == 4


def test_median_scaling_recovers_a_prediction_off_by_a_constant():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1.0, 70.0, size=(6, 9))
    m = depth_metrics(gt, gt * 0.37, min_depth=0.1, max_depth=80.0, median_scaling=True)
    assert m["ratio"] == pytest.approx(1 / 0.37)
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    assert m["rmse"] == pytest.approx(0.0, abs=1e-9)
    assert m["a1"] == 1.0
    unscaled = depth_metrics(gt, gt * 0.37, 0.1, 80.0, median_scaling=False)
    assert unscaled["abs_rel"] == pytest.approx(0.63)  # |g - 0.37 g| / g


def test_bounds_are_strict_and_the_prediction_is_clamped():
    gt = np.array([0.1, 0.5, 40.0, 80.0, 0.0])
    pred = np.array([1.0, 1000.0, 1.0, 1.0, 1.0])
    m = depth_metrics(gt, pred, min_depth=0.1, max_depth=40.0, median_scaling=False)
    assert m["valid_pixels"] == 1  # only 0.5: 0.1 and 40 are on the (excluded) bounds, 80 beyond, 0 is no GT
    assert m["abs_rel"] == pytest.approx((40.0 - 0.5) / 0.5)  # 1000 clamped to max_depth 40


def test_an_image_without_valid_pixels_returns_none():
    assert depth_metrics(np.zeros((3, 3)), np.ones((3, 3)), 0.1, 80.0, True) is None
    assert depth_metrics(np.full((2, 2), 90.0), np.ones((2, 2)), 0.1, 80.0, True) is None
    beyond_cap = np.full((2, 2), 70.0)
    assert evaluate_image(beyond_cap, np.ones((2, 2)), "robotcar_adds", 40.0, "median") is None
    assert evaluate_image(np.zeros((2, 2)), np.ones((2, 2)), "nuscenes_md4all", 80.0, "median") is None


def test_a_non_positive_prediction_is_refused():
    with pytest.raises(ValueError, match="finite and > 0"):
        depth_metrics(np.array([1.0, 2.0]), np.array([0.0, 2.0]), 0.1, 80.0, True)
    with pytest.raises(ValueError, match="same shape"):
        depth_metrics(np.ones((2, 2)), np.ones((2, 3)), 0.1, 80.0, True)


# ---------------------------------------------------------------------------------------------------------
# Means over images
# ---------------------------------------------------------------------------------------------------------


def test_mean_is_over_images_not_over_pooled_pixels():
    a = depth_metrics(np.array([1.0]), np.array([2.0]), 0.1, 80.0, False)  # 1 pixel, abs_rel |1-2|/1 = 1
    b = depth_metrics(np.ones(3), np.ones(3), 0.1, 80.0, False)  # 3 perfect pixels, abs_rel 0
    mean = mean_metrics([a, b, None])  # None (no valid pixel) is skipped
    assert mean["abs_rel"] == pytest.approx((1.0 + 0.0) / 2)  # 0.5 over images
    pooled = depth_metrics(np.ones(4), np.array([2.0, 1, 1, 1]), 0.1, 80.0, False)
    assert pooled["abs_rel"] == pytest.approx(1.0 / 4)  # 0.25 over the 4 pooled pixels: not the protocol
    assert set(mean) == set(METRIC_NAMES)
    assert mean_metrics([None]) == {name: None for name in METRIC_NAMES}


def test_ratio_summary_is_monodepth2s_median_and_relative_std():
    s = ratio_summary([1.0, 2.0, 4.0])
    assert s["ratio_median"] == 2.0
    assert s["ratio_std"] == pytest.approx(np.std([0.5, 1.0, 2.0]))
    assert ratio_summary([]) == {"ratio_median": None, "ratio_std": None}


def test_binned_abs_rel_sums():
    sums, counts = binned_abs_rel_sums(np.array([1.0, 6.0, 7.0, 12.0]), np.array([2.0, 6.0, 14.0, 1.0]), [0, 5, 10])
    # bin [0, 5): g=1 -> |1-2|/1 = 1;  bin [5, 10]: g=6 -> 0, g=7 -> |7-14|/7 = 1;  g=12 outside the edges
    assert sums.tolist() == pytest.approx([1.0, 1.0])
    assert counts.tolist() == [1, 2]


# ---------------------------------------------------------------------------------------------------------
# Protocols: the order of operations
# ---------------------------------------------------------------------------------------------------------

ORDER_GT = np.array([2.0, 4.0, 30.0, 50.0, 70.0])
ORDER_PRED = np.array([1.0, 2.0, 3.0, 4.0, 5.0])


def test_adds_scales_over_all_gt_before_the_cap():
    m = evaluate_image(ORDER_GT, ORDER_PRED, "robotcar_adds", 40.0, "median")
    # ratio over all 5 GT pixels: median(gt) / median(pred) = 30 / 3 = 10 -> pred 10, 20, 30, 40, 50
    # then keep gt <= 40: (2, 10), (4, 20), (30, 30) -> abs_rel (8/2 + 16/4 + 0) / 3 = 8/3
    assert m["ratio"] == pytest.approx(10.0)
    assert m["valid_pixels"] == 3
    assert m["abs_rel"] == pytest.approx(8 / 3)


def test_rnw_caps_before_scaling():
    m = evaluate_image(ORDER_GT, ORDER_PRED, "robotcar_rnw", 40.0, "median")
    # mask 1e-5 < gt < 40 first: gt 2, 4, 30 and pred 1, 2, 3 -> ratio median 4 / median 2 = 2
    # pred 2, 4, 6 (clip [1e-5, 40]) -> abs_rel (0 + 0 + 24/30) / 3 = 0.8 / 3
    assert m["ratio"] == pytest.approx(2.0)
    assert m["valid_pixels"] == 3
    assert m["abs_rel"] == pytest.approx(0.8 / 3)
    md4all = evaluate_image(ORDER_GT, ORDER_PRED, "nuscenes_md4all", 40.0, "median")  # same order, 0.1 floor
    assert md4all["abs_rel"] == pytest.approx(0.8 / 3)


def test_adds_cap_is_inclusive_and_clamp_is_fixed():
    gt = np.array([40.0, 10.0])
    pred = np.array([200.0, 10.0])
    m = evaluate_image(gt, pred, "robotcar_adds", 40.0, "none")
    # gt == cap is kept (ADDS: gt <= cap); pred 200 is clamped to ADDS's fixed 80, not to the cap
    assert m["valid_pixels"] == 2
    assert m["abs_rel"] == pytest.approx((40.0 / 40.0 + 0.0) / 2)
    rnw = evaluate_image(gt, pred, "robotcar_rnw", 40.0, "none")  # gt < cap strictly: 40 is dropped
    assert rnw["valid_pixels"] == 1


def test_scaling_none_skips_the_ratio_in_every_protocol():
    for name in PROTOCOLS:
        m = evaluate_image(ORDER_GT, ORDER_PRED * 10, name, 40.0, "none")
        assert m["ratio"] == 1.0
    with pytest.raises(ValueError, match="scaling"):
        evaluate_image(ORDER_GT, ORDER_PRED, "robotcar_adds", 40.0, "mean")


def test_protocol_registry_matches_the_config_schema():
    assert set(PROTOCOLS) == set(typing.get_args(ProtocolName))
    for dataset, name in EvalConfig().protocols.items():
        assert get_protocol(name, dataset).dataset == dataset
    with pytest.raises(ProtocolError, match="defined for robotcar"):
        get_protocol("robotcar_adds", "nuscenes")
    with pytest.raises(ProtocolError, match="unknown protocol"):
        get_protocol("kitti_eigen")


def test_rnw_refuses_frames_of_another_crop():
    rnw = get_protocol("robotcar_rnw")
    rnw.check_crop((64, 160, 1152, 640))
    with pytest.raises(ProtocolError, match="Mstar"):
        rnw.check_crop((0, 160, 1280, 640))
    adds = get_protocol("robotcar_adds")
    adds.check_crop((64, 160, 1152, 640))  # ADDS's order on another field of view: allowed, noted in the report
    assert not adds.crop_matches((64, 160, 1152, 640)) and adds.crop_matches((0, 160, 1280, 640))


def test_resizing_the_prediction_to_the_gt():
    disp = np.array([[0.5, 0.25], [0.1, 0.2]], dtype=np.float32)
    near = to_gt_resolution(disp, (4, 4), "nearest")
    assert near.shape == (4, 4)
    assert near[:2, :2] == pytest.approx(np.full((2, 2), 2.0)) and near[2:, 2:] == pytest.approx(np.full((2, 2), 5.0))
    flat = np.full((2, 3), 0.5, dtype=np.float32)
    for mode in ("disparity_bilinear", "nearest", "depth_bilinear_aligned"):
        assert to_gt_resolution(flat, (6, 4), mode) == pytest.approx(np.full((4, 6), 2.0))
    aligned = to_gt_resolution(np.array([[1.0, 0.25]], dtype=np.float32), (3, 1), "depth_bilinear_aligned")
    assert aligned.ravel() == pytest.approx([1.0, 2.5, 4.0])  # corners kept, depth (not disparity) interpolated
    with pytest.raises(ValueError, match="resize"):
        to_gt_resolution(flat, (6, 4), "cubic")


# ---------------------------------------------------------------------------------------------------------
# The eval params section
# ---------------------------------------------------------------------------------------------------------


def test_eval_config_defaults_and_validation():
    cfg = EvalConfig()
    assert cfg.caps_of("robotcar") == (40.0, 60.0) and cfg.caps_of("nuscenes") == (80.0,)
    assert cfg.bins_m[0] == 0.0 and cfg.bins_m[-1] == 80.0 and len(cfg.bins_m) == 17
    assert build(EvalConfig, {"caps_m": {"robotcar": [60, 40]}}).caps_of("robotcar") == (40.0, 60.0)
    for bad in ({"caps_m": {"robotcar": [40.5]}}, {"caps_m": {"robotcar": []}}, {"bins_m": [0, 10, 5]},
                {"batch_size": 0}, {"protocols": {"robotcar": "kitti"}}, {"scaling": "mean"}):
        with pytest.raises(ConfigError):
            build(EvalConfig, bad, "eval")
    with pytest.raises(ConfigError, match="no caps"):
        EvalConfig(caps_m={}).caps_of("robotcar")
