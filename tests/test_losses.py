"""Known-answer checks of the loss functions (pipeline.losses)."""

from __future__ import annotations

import pytest
import torch

from pipeline.losses import (
    edge_aware_smoothness,
    photometric_error,
    reprojection_loss,
    self_distillation_loss,
    ssim_dissimilarity,
    velocity_loss,
)

B, H, W = 2, 16, 24


def _image(seed: int, shape=(B, 3, H, W)) -> torch.Tensor:
    return torch.rand(shape, generator=torch.Generator().manual_seed(seed))


def _const(value: float, channels: int = 3) -> torch.Tensor:
    return torch.full((B, channels, H, W), value)


# --- photometric -----------------------------------------------------------------------------------------


def test_ssim_and_photometric_error_vanish_on_identical_images():
    x = _image(0)
    assert ssim_dissimilarity(x, x).shape == (B, 3, H, W)
    assert torch.allclose(ssim_dissimilarity(x, x), torch.zeros(()), atol=1e-6)
    assert photometric_error(x, x, 0.85).shape == (B, 1, H, W)
    assert torch.allclose(photometric_error(x, x, 0.85), torch.zeros(()), atol=1e-6)


def test_ssim_of_different_images_is_positive_and_bounded():
    x, y = _image(0), _image(1)
    d = ssim_dissimilarity(x, y)
    assert (d >= 0).all() and (d <= 1).all() and d.mean() > 0.1
    # structure reversed (negated contrast) is worse than unrelated noise
    assert ssim_dissimilarity(x, 1 - x).mean() > d.mean()


def test_photometric_error_with_alpha_zero_is_the_channel_mean_l1():
    target = _const(0.5)
    pred = target.clone()
    pred[:, 0] += 0.3
    pred[:, 2] -= 0.15
    assert torch.allclose(photometric_error(pred, target, 0.0), torch.full((B, 1, H, W), 0.45 / 3))
    # alpha weights SSIM against L1 (Eq. 3)
    mixed = photometric_error(pred, target, 0.85)
    expected = 0.85 * ssim_dissimilarity(pred, target).mean(1, keepdim=True) + 0.15 * 0.45 / 3
    assert torch.allclose(mixed, expected)


def test_reprojection_loss_is_zero_when_a_warped_source_is_the_target():
    target = _image(2)
    sources = [_image(3), _image(4)]
    loss, mask, per_pixel = reprojection_loss(target, [target.clone(), _image(5)], sources, 0.85, True, True)
    assert loss < 1e-5 and per_pixel.shape == (B, 1, H, W)
    assert mask.dtype == torch.bool and mask.all()


def test_automask_drops_pixels_the_unwarped_source_already_explains():
    target = _image(6)
    static = target.clone()  # a source that matches without warping (no motion / moving with the camera)
    bad_warp = _image(7)
    loss, mask, per_pixel = reprojection_loss(target, [bad_warp], [static], 0.85, True, True, identity_noise=1e-5)
    assert not mask.any()
    assert loss < 1e-4  # identity error (+ tiny noise), not the bad reprojection
    # half the image moves: the automask keeps only the half the warp explains better
    moving = target.clone()
    moving[..., : W // 2] = _image(8)[..., : W // 2]
    _, mask, _ = reprojection_loss(target, [target.clone()], [moving], 0.0, True, True, identity_noise=0.0)
    assert mask[..., : W // 2].all() and not mask[..., W // 2 :].any()
    _, none, _ = reprojection_loss(target, [bad_warp], [static], 0.85, automask=False, min_reprojection=True)
    assert none is None


def test_min_versus_average_reprojection_on_two_sources():
    # alpha = 0 (pure L1) against a black target: errors are the constant values themselves.
    target = _const(0.0)
    w1, w2 = _const(0.2), _const(0.6)
    w1[..., W // 2 :], w2[..., W // 2 :] = 0.6, 0.2  # each source is the better one on one half
    loss_min, _, px_min = reprojection_loss(target, [w1, w2], [], 0.0, automask=False, min_reprojection=True)
    loss_avg, _, px_avg = reprojection_loss(target, [w1, w2], [], 0.0, automask=False, min_reprojection=False)
    assert torch.allclose(px_min, torch.full_like(px_min, 0.2)) and torch.isclose(loss_min, torch.tensor(0.2))
    assert torch.allclose(px_avg, torch.full_like(px_avg, 0.4)) and torch.isclose(loss_avg, torch.tensor(0.4))
    # unwarped sources at 0.3 each: min-reprojection (0.2) beats them everywhere, the average (0.4) nowhere
    identity = [_const(0.3), _const(0.3)]
    loss, mask, _ = reprojection_loss(target, [w1, w2], identity, 0.0, True, True, identity_noise=0.0)
    assert mask.all() and torch.isclose(loss, torch.tensor(0.2))
    loss, mask, _ = reprojection_loss(target, [w1, w2], identity, 0.0, True, False, identity_noise=0.0)
    assert not mask.any() and torch.isclose(loss, torch.tensor(0.3))


def test_identity_noise_is_reproducible_with_a_generator():
    target, warped, source = _image(9), [_image(10)], [_image(11)]

    def run(seed):
        g = torch.Generator().manual_seed(seed)
        return reprojection_loss(target, warped, source, 0.85, True, True, identity_noise=1e-3, generator=g)[2]

    assert torch.equal(run(0), run(0)) and not torch.equal(run(0), run(1))


def test_photometric_losses_are_float32_under_bf16_autocast():
    target, warped = _image(12), _image(13)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss, _, px = reprojection_loss(target, [warped.bfloat16()], [warped], 0.85, True, True)
    assert px.dtype == torch.float32
    ref = reprojection_loss(target, [warped.bfloat16().float()], [warped], 0.85, True, True)[0]
    assert torch.isclose(loss, ref, atol=1e-4)


def test_reprojection_loss_rejects_missing_inputs():
    with pytest.raises(ValueError):
        reprojection_loss(_image(0), [], [], 0.85, False, True)
    with pytest.raises(ValueError):
        reprojection_loss(_image(0), [_image(1)], [], 0.85, True, True)


# --- smoothness ------------------------------------------------------------------------------------------


def _step(column: int, low: float = 1.0, high: float = 2.0, channels: int = 1) -> torch.Tensor:
    x = torch.full((B, channels, H, W), low)
    x[..., column:] = high
    return x


def test_smoothness_is_zero_for_a_constant_disparity():
    assert edge_aware_smoothness(torch.full((B, 1, H, W), 0.3), _image(14)) == 0


def test_smoothness_is_invariant_to_the_disparity_scale():
    disp, image = _image(15, (B, 1, H, W)) + 0.1, _image(16)
    assert torch.isclose(edge_aware_smoothness(disp, image), edge_aware_smoothness(7.5 * disp, image), rtol=1e-5)


def test_smoothness_is_lower_when_disparity_edges_follow_image_edges():
    image = _step(12, 0.0, 1.0, channels=3)
    aligned = edge_aware_smoothness(_step(12), image)
    misaligned = edge_aware_smoothness(_step(6), image)
    assert aligned < misaligned
    # hand-computed: one step of 1 per row, normalised by the mean disparity, over the W-1 column pairs;
    # where the image steps too (|dx I| = 1) it is damped by exp(-1); y gradients are all 0
    mean_aligned, mean_misaligned = (12 * 1 + 12 * 2) / W, (6 * 1 + 18 * 2) / W
    assert torch.isclose(misaligned, torch.tensor(1 / mean_misaligned / (W - 1)), rtol=1e-5)
    assert torch.isclose(aligned, torch.exp(torch.tensor(-1.0)) / mean_aligned / (W - 1), rtol=1e-5)


# --- self-distillation -----------------------------------------------------------------------------------


def test_self_distillation_vanishes_when_branches_agree_or_nothing_is_translated():
    d = _image(17, (B, 1, H, W))
    assert self_distillation_loss(d, d.clone(), torch.tensor([True, True])) == 0
    hard = _image(18, (B, 1, H, W)).requires_grad_()
    zero = self_distillation_loss(hard, d, torch.tensor([False, False]))
    assert zero == 0
    zero.backward()  # still attached to the graph
    assert hard.grad is not None and (hard.grad == 0).all()


def test_self_distillation_hand_computed_on_translated_samples_only():
    hard = torch.zeros(3, 1, 2, 2)
    easy = torch.zeros(3, 1, 2, 2)
    hard[0] = 0.5  # translated: squared error 0.25 everywhere
    hard[1, 0, 0, 0] = 1.0  # translated: one pixel of four at 1 -> 0.25 (MSE), 0.25 (L1)
    hard[2] = 9.0  # not translated: ignored
    translated = torch.tensor([True, True, False])
    assert torch.isclose(self_distillation_loss(hard, easy, translated, "mse"), torch.tensor((0.25 + 0.25) / 2))
    assert torch.isclose(self_distillation_loss(hard, easy, translated, "l1"), torch.tensor((0.5 + 0.25) / 2))
    assert torch.isclose(self_distillation_loss(hard, easy, torch.tensor([False, True, False])), torch.tensor(0.25))
    with pytest.raises(ValueError):
        self_distillation_loss(hard, easy, translated, "l2")


def test_self_distillation_trains_the_hard_branch_only():
    hard = _image(19, (B, 1, H, W)).requires_grad_()
    easy = _image(20, (B, 1, H, W)).requires_grad_()
    self_distillation_loss(hard, easy, torch.tensor([True, False])).backward()
    assert easy.grad is None
    assert hard.grad[0].abs().sum() > 0 and (hard.grad[1] == 0).all()
    assert torch.allclose(hard.grad[0], 2 * (hard[0] - easy[0]).detach() / (H * W))


# --- velocity --------------------------------------------------------------------------------------------


def test_velocity_loss_hand_computed_and_ignores_missing_targets():
    translation = torch.tensor([[3.0, 0.0, 4.0], [0.0, 1.0, 0.0], [1.0, 1.0, 1.0]], requires_grad=True)
    target = torch.tensor([4.0, 1.5, float("nan")])
    loss = velocity_loss(translation, target)
    assert torch.isclose(loss, torch.tensor((1.0 + 0.5) / 2))
    loss.backward()
    assert torch.isfinite(translation.grad).all() and (translation.grad[2] == 0).all()
    # d|‖t‖ - s|/dt = sign(‖t‖ - s) t / ‖t‖, over 2 samples
    assert torch.allclose(translation.grad[0], torch.tensor([0.6, 0.0, 0.8]) / 2)
    none = velocity_loss(translation, torch.full((3,), float("nan")))
    assert none == 0 and none.requires_grad


def test_ssim_local_mean_is_the_reflection_padded_3x3_average_and_its_backward_the_adjoint():
    """The 3-tap sums equal Monodepth2's AvgPool2d(3, 1)(ReflectionPad2d(1)(x)), a hand case, and the written-out
    backward equals autograd's gradient of that reference (and passes gradcheck in float64)."""
    import torch.nn.functional as F

    from pipeline.losses.ssim import box_mean

    x = torch.rand(2, 3, 7, 11, generator=torch.Generator().manual_seed(0), requires_grad=True)
    reference = F.avg_pool2d(F.pad(x, (1, 1, 1, 1), mode="reflect"), 3, stride=1)
    assert torch.allclose(box_mean(x), reference, atol=1e-6)
    ramp = torch.arange(9.0).reshape(1, 1, 3, 3)  # rows 0 1 2 / 3 4 5 / 6 7 8
    # corner (0, 0): reflection gives the window rows (4 3 4 / 1 0 1 / 4 3 4) -> mean 24 / 9
    assert float(box_mean(ramp)[0, 0, 0, 0]) == pytest.approx(24.0 / 9.0)
    assert float(box_mean(ramp)[0, 0, 1, 1]) == pytest.approx(4.0)
    weights = torch.rand(2, 3, 7, 11, generator=torch.Generator().manual_seed(1))
    (expected,) = torch.autograd.grad((reference * weights).sum(), x)
    (got,) = torch.autograd.grad((box_mean(x) * weights).sum(), x)
    assert torch.allclose(got, expected, atol=1e-6)
    small = torch.rand(2, 5, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(2), requires_grad=True)
    assert torch.autograd.gradcheck(box_mean, (small,))
    assert box_mean(torch.rand(2, 3, 1, 2, 5)).shape == (2, 3, 1, 2, 5)  # any leading dimensions
    with pytest.raises(ValueError):
        box_mean(torch.rand(1, 1, 1, 5))  # no reflected window on a single row


def test_mean_normalised_self_distillation_ignores_a_global_scale():
    easy = _image(21, (B, 1, H, W)) + 0.1
    hard = (easy * (1 + 0.2 * _image(22, (B, 1, H, W)))).requires_grad_()
    translated = torch.tensor([True, True])
    plain = self_distillation_loss(hard, easy, translated)
    normalised = self_distillation_loss(hard, easy, translated, mean_normalised=True)
    # the plain loss grows as the square of the disparity scale; the normalised one does not move
    assert torch.isclose(self_distillation_loss(hard * 3, easy * 3, translated), 9 * plain, rtol=1e-5)
    for k_hard, k_easy in ((3.0, 3.0), (0.2, 1.0), (1.0, 7.0)):
        scaled = self_distillation_loss(hard * k_hard, easy * k_easy, translated, mean_normalised=True)
        assert torch.isclose(scaled, normalised, rtol=1e-5)
    # hand-computed: one 1x2 map [1, 3] against [2, 2] -> [0.5, 1.5] vs [1, 1] -> MSE 0.25
    h, e = torch.tensor([[[[1.0, 3.0]]]]), torch.tensor([[[[2.0, 2.0]]]])
    assert torch.isclose(self_distillation_loss(h, e, torch.tensor([True]), mean_normalised=True), torch.tensor(0.25))
    # no gradient along the hard branch's own scale: d/dk L(k * hard) = <grad, hard> = 0
    normalised.backward()
    assert abs(float((hard.grad * hard.detach()).sum())) < 1e-6 * float(hard.grad.abs().sum())
