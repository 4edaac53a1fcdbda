"""Known answers of the realism figures (pipeline/synthetic/realism.py) and the paired-render frame choices."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.data.stretches import stretch_indices
from pipeline.synthetic import realism as rz


def _palette_frames(rng, n_frames: int, shape=(60, 60), colours: int = 6) -> list[np.ndarray]:
    """Frames whose pixels take one of a few colours, each at the centre of a lookup level (exactly quantised)."""
    levels = (rng.integers(0, rz.LOOKUP_LEVELS, size=(colours, 3)) + 0.5) / rz.LOOKUP_LEVELS
    return [levels[rng.integers(0, colours, size=shape)].astype(np.float32) for _ in range(n_frames)]


def test_lookup_r2_is_one_for_an_exact_recolouring():
    rng = np.random.default_rng(0)
    day = _palette_frames(rng, 4)
    # night = a fixed, nonlinear function of the day colour (the same everywhere in the image)
    night = [np.stack([0.1 * d[..., 0] ** 2, 0.5 * d[..., 2], 0.05 + 0.2 * d[..., 1]], -1) for d in day]
    assert rz.lookup_r2(day, night, [0, 0, 1, 1]) == pytest.approx(1.0, abs=1e-9)


def test_lookup_r2_is_about_zero_for_independent_noise():
    rng = np.random.default_rng(1)
    day = [rng.random((120, 120, 3), dtype=np.float32) for _ in range(4)]
    night = [rng.random((120, 120, 3), dtype=np.float32) for _ in range(4)]
    # 2 levels x 2x2 cells: 32 keys of ~900 pixels each; a key mean of n draws costs -1/n of R^2
    r2 = rz.lookup_r2(day, night, [0, 1, 0, 1], levels=2, cells=2)
    assert -0.01 < r2 <= 0.001


def test_lookup_r2_is_scored_on_held_out_frames_only():
    # a recolouring that changes between the halves cannot be learned from the other half
    rng = np.random.default_rng(2)
    day = _palette_frames(rng, 4)
    night = [d * (0.2 if i < 2 else 0.8) for i, d in enumerate(day)]
    assert rz.lookup_r2(day, night, [0, 0, 1, 1]) < 0.0
    with pytest.raises(ValueError, match="both folds"):
        rz.lookup_r2(day, night, [0, 0, 0, 0])


def test_halves_keep_groups_together():
    folds = rz.halves(["b", "a", "c", "a", "d", "d"])
    assert folds.tolist() == [0, 0, 1, 0, 1, 1]  # a, b | c, d
    assert rz.halves(["x", "y"]).tolist() == [0, 1]


def test_local_snr_recovers_a_known_noise():
    rng = np.random.default_rng(3)
    h, w, sigma = 200, 200, 0.05
    signal = np.full((h, w, 3), 0.5, np.float32)
    signal[:, w // 2:] = 0.025  # SNR 0.5 on the right half, 10 on the left
    a = signal + sigma * rng.standard_normal((h, w, 3), dtype=np.float32)
    b = signal + sigma * rng.standard_normal((h, w, 3), dtype=np.float32)
    snr = rz.local_snr(a, b)
    assert np.median(snr[:, : w // 2 - 10]) == pytest.approx(10.0, rel=0.1)
    assert np.median(snr[:, w // 2 + 10:]) == pytest.approx(0.5, rel=0.1)
    depth = np.ones((h, w), np.float32)
    depth[:, w // 2 - 10 : w // 2 + 10] = 0  # no GT where the window straddles the edge
    depth[:50] = 0  # ... nor in the top quarter: GT pixels only count
    assert rz.low_snr_fraction([(a, b)], [depth]) == pytest.approx(0.5, abs=0.01)


def test_a_black_pixel_with_clipped_noise_reads_below_one():
    rng = np.random.default_rng(4)
    a = np.clip(0.05 * rng.standard_normal((100, 100, 3), dtype=np.float32), 0, 1)
    b = np.clip(0.05 * rng.standard_normal((100, 100, 3), dtype=np.float32), 0, 1)
    # half-normal: mean sigma / sqrt(2 pi), std sigma sqrt(1/2 - 1/(2 pi)): ratio 0.69
    assert np.median(rz.local_snr(a, b)) == pytest.approx(0.69, abs=0.05)


def test_identical_renders_have_no_noise_and_black_records_nothing():
    a = np.full((20, 20, 3), 0.1, np.float32)
    assert np.isinf(rz.local_snr(a, a)).all()
    assert rz.low_snr_fraction([(a, a)], [np.ones((20, 20))]) == 0.0
    black = np.zeros_like(a)  # crushed to 0 in both renders: no signal, not a noise-free one
    assert (rz.local_snr(black, black) == 0).all()
    assert rz.low_snr_fraction([(black, black), (a, a)], [np.ones((20, 20))] * 2) == 0.5


def test_glare_needs_a_blob_saturated_in_all_channels():
    big = np.zeros((1000, 1000, 3), np.uint8)  # the blob must cover 2e-4 of it: 200 px
    big[100:115, 100:115] = 255  # 225 px
    small = np.zeros_like(big)
    small[100:110, 100:110] = 255  # 100 px
    tinted = big.copy()
    tinted[..., 2] = np.minimum(tinted[..., 2], 254)  # orange, not clipped white
    scattered = np.zeros_like(big)
    scattered[::4, ::4] = 255  # many single pixels: no blob
    assert rz.largest_saturated_blob(big) == 225
    assert rz.glare_frame_fraction([big, small, tinted, scattered]) == 0.25


def test_p90_depth_cv_of_known_frames():
    depths = [np.full((10, 10), d, np.float32) for d in (10.0, 20.0, 30.0)]
    depths[0][:9] = 0  # sky (90 % of the frame) is not depth
    assert rz.p90_depth_cv(depths) == pytest.approx(np.std([10, 20, 30]) / 20.0)


def test_prior_is_exact_when_other_clusters_see_the_same_depth_up_to_scale():
    rng = np.random.default_rng(5)
    base = rng.uniform(2, 50, size=(40, 60))
    base[:5] = 0  # sky
    depths = [base, base, 2 * base, 2 * base]
    value, scored = rz.prior_abs_rel(depths, ["a", "a", "b", "b"], cell_px=1, cap_m=1000)
    assert scored == 4 and value == pytest.approx(0.0, abs=1e-12)  # median scaling removes the factor 2
    assert rz.prior_abs_rel(depths, ["a"] * 4, cell_px=1, cap_m=1000) == (None, 0)


def test_prior_abs_rel_of_a_known_error():
    gt = np.full((10, 10), 10.0)
    other = np.full((10, 10), 10.0)
    other[:, 5:] = 20.0  # the prior is 10 | 20; median scaling by 10 / 15 ... checked by hand below
    value, _ = rz.prior_abs_rel([gt, other], [0, 1], cell_px=1, cap_m=100)
    # frame 0: prior 10|20, ratio median(gt)=10 / median(prior)=15 -> 6.67|13.3, abs_rel (1/3 + 1/3) / 2
    # frame 1: prior 10 flat, ratio 15/10 -> 15 everywhere, abs_rel (0.5 + 0.25) / 2
    assert value == pytest.approx((1 / 3 + 0.375) / 2)
    capped, _ = rz.prior_abs_rel([gt, other], [0, 1], cell_px=1, cap_m=15)  # frame 1 keeps its 10 m half only
    assert capped == pytest.approx((1 / 3 + 0.0) / 2)


def test_the_realism_prior_cuts_stretches_as_the_evaluation_does():
    """The stretch cut restarts the travelled distance at each stretch's first frame, unlike
    floor(cumulative / stretch_m) (which would give 0, 0, 0, 0, 1, 1, 1, 2, 2): 0-90 m is one stretch,
    120-210 m the next, 240 m a third."""
    x = np.array([0, 30, 60, 90, 120, 150, 150, 210, 240], float)
    positions = list(np.stack([x, np.zeros_like(x), np.zeros_like(x)], 1))
    timestamps = [i * 100_000 for i in range(len(x))]
    assert stretch_indices(timestamps, positions, 100, fallback_frames=1) == [0, 0, 0, 0, 1, 1, 1, 1, 2]


def test_reflection_dominated_fraction_counts_road_pixels_above_the_share():
    share = np.array([[0.0, 0.2, 0.31, 0.9], [0.5, 0.5, 0.0, 0.0]], np.float32)
    road = np.array([[True, True, True, True], [False, False, True, True]])
    assert rz.reflection_dominated_fraction([share], [road]) == pytest.approx(2 / 6)  # 0.31, 0.9; not the 0.5s
    assert np.isnan(rz.reflection_dominated_fraction([share], [np.zeros_like(road)]))


def test_no_direct_sun_fraction_counts_surface_pixels_only():
    lux = np.array([[0.0, 0.0, 50_000.0], [0.0, 1e4, 0.0]], np.float32)
    surface = np.array([[True, True, True], [True, True, False]])  # the last pixel is sky
    assert rz.no_direct_sun_fraction([lux, lux], [surface, surface]) == pytest.approx(3 / 5)


def test_cast_shadow_fraction_counts_only_sun_facing_pixels_in_shadow():
    lux = np.array([[0.0, 0.0, 5.0], [0.0, 2.0, 0.0]])
    facing = np.array([[True, False, True], [True, True, True]])
    surface = np.array([[True, True, True], [True, True, False]])
    # surface pixels: 5; unlit: (0,0) facing, (0,1) facing away, (1,0) facing -> 2 cast shadows
    assert rz.cast_shadow_fraction([lux], [facing], [surface]) == pytest.approx(2 / 5)
    assert rz.no_direct_sun_fraction([lux], [surface]) == pytest.approx(3 / 5)


@pytest.fixture(scope="module")
def tiny_plans():
    from pipeline.config import load_params
    from pipeline.synthetic.generate import make_plans
    from tests.conftest import PARAMS

    cfg = load_params(PARAMS).synth
    return make_plans(cfg, "tiny", cfg.seed)


def test_paired_frame_choices(tiny_plans):
    from pipeline.synthetic import paired

    scenes = tiny_plans.nuscenes.scenes
    streets = paired.street_scenes(tiny_plans)
    assert len({scenes[i].world_key for i in streets}) == len(streets) == len({e.world_key for e in scenes})
    assert all(scenes[i].spec.condition == "day-clear" for i in streets if any(
        e.world_key == scenes[i].world_key and e.spec.condition == "day-clear" for e in scenes))
    score = paired.nuscenes_score_frames(tiny_plans, 100)
    assert score and all(scenes[r.index].spec.split == "val" and scenes[r.index].spec.condition == "day-clear"
                         for r in score)
    run = tiny_plans.robotcar.runs[paired.robotcar_score_frames(tiny_plans, 1)[0].index]
    test = {int(t) for t, c in zip(run.frame_us, run.frame_chunk) if c == run.frame_chunk.max()}
    assert run.condition == "day-clear" and {r.t_us for r in paired.robotcar_score_frames(tiny_plans, 100)} == test
    check = paired.robotcar_check_frames(tiny_plans, 4)
    assert len(check) == 4 and rz.halves([r.group for r in check]).tolist() == [0, 0, 1, 1]


def test_the_noise_twin_changes_the_noise_only(tiny_plans):
    from pipeline.synthetic import paired

    ref = paired.robotcar_check_frames(tiny_plans, 1)[0]
    a, b = paired.render_pair(tiny_plans, paired.noise_twin(tiny_plans), ref, "night")
    diff = a.rgb.astype(np.float64) - b.rgb
    assert np.array_equal(a.depth, b.depth) and np.abs(diff).max() > 0  # other noise, same frame
    assert abs(diff.mean()) < 0.1 * diff.std()  # zero-mean: no change of the scene itself
