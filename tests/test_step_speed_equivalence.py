"""The training step's batched photometric loss against a straightforward reference formulation.

The reference is Monodepth2's procedure written out plainly: every scale's disparity upsampled bilinearly to
the input size, every source warped on its own with :func:`pipeline.geometry.warp.warp`, SSIM from
``AvgPool2d(3, 1)(ReflectionPad2d(1)(.))`` recomputed for every pair, the identity errors per scale, the noise
drawn per scale, the per-pixel minimum. The step's version (one warp call for all scales and sources, shared
target statistics, the written-out box-filter backward) must give the same losses, masks and gradients.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from pipeline.config import LossConfig, ModelConfig
from pipeline.geometry.warp import disp_to_depth, transformation_from_parameters, warp, warp_all
from pipeline.losses import edge_aware_smoothness, self_distillation_loss
from pipeline.train.step import SOURCES, multiscale_photometric, training_losses

B, H, W = 2, 32, 64
C1, C2 = 0.01**2, 0.03**2


def _batch(seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    easy = torch.rand(B, 3, 3, H, W, generator=g)
    k = torch.eye(4).repeat(B, 1, 1)
    k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2] = 0.8 * W, 1.6 * H, W / 2 - 0.5, H / 2 - 0.5
    world = torch.eye(4, dtype=torch.float64).repeat(B, 3, 1, 1)
    for slot, sign in ((1, -1.0), (2, 1.0)):
        motion = transformation_from_parameters(0.02 * torch.randn(B, 3, generator=g, dtype=torch.float64),
                                                sign * torch.tensor([[0.1, 0.05, 0.6]], dtype=torch.float64),
                                                invert=False)
        world[:, slot] = motion
    return {"hard": easy[:, 0] * 0.8 + 0.1, "easy": easy, "easy_aug": easy * 0.9 + 0.05, "K": k,
            "inv_K": torch.linalg.inv(k), "T_world_cam": world, "translated": torch.tensor([True, False]),
            "translation_m": torch.full((B, 2), 0.6)}


def _disps(seed: int, scales=(0, 1, 2, 3)) -> dict[int, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {s: (0.02 + 0.3 * torch.rand(B, 1, H >> s, W >> s, generator=g)).requires_grad_() for s in scales}


def _poses(batch: dict) -> dict[int, torch.Tensor]:
    world = batch["T_world_cam"]
    return {s: (torch.linalg.inv(world[:, s]) @ world[:, 0]).float() for s in SOURCES}


def reference_pe(x: torch.Tensor, y: torch.Tensor, alpha: float) -> torch.Tensor:
    """Monodepth2's SSIM module and pe, (B, 1, H, W)."""
    pool = torch.nn.AvgPool2d(3, 1)
    pad = torch.nn.ReflectionPad2d(1)
    x, y = pad(x), pad(y)
    mu_x, mu_y = pool(x), pool(y)
    sigma_x, sigma_y, sigma_xy = pool(x * x) - mu_x**2, pool(y * y) - mu_y**2, pool(x * y) - mu_x * mu_y
    ssim_n = (2 * mu_x * mu_y + C1) * (2 * sigma_xy + C2)
    ssim_d = (mu_x**2 + mu_y**2 + C1) * (sigma_x + sigma_y + C2)
    ssim = torch.clamp((1 - ssim_n / ssim_d) / 2, 0, 1).mean(1, True)
    l1 = (x - y).abs()[..., 1:-1, 1:-1].mean(1, True)
    return alpha * ssim + (1 - alpha) * l1


def reference_photometric(batch, disps, poses, model_cfg: ModelConfig, loss_cfg: LossConfig, generator):
    """``{scale: (L_p, automask, depth)}`` the plain way (module docstring)."""
    easy, alpha = batch["easy"], loss_cfg.ssim_alpha
    target = easy[:, 0]
    out = {}
    for s in model_cfg.scales:
        full = F.interpolate(disps[s], size=(H, W), mode="bilinear", align_corners=False)
        _, depth = disp_to_depth(full, model_cfg.min_depth, model_cfg.max_depth)
        reprojection = torch.cat([reference_pe(warp(easy[:, slot], depth, poses[slot], batch["K"], batch["inv_K"])[0],
                                               target, alpha) for slot in SOURCES], 1)
        if not loss_cfg.min_reprojection:
            reprojection = reprojection.mean(1, keepdim=True)
        if not loss_cfg.automask:
            out[s] = (reprojection.min(1, keepdim=True).values.mean(), None, depth)
            continue
        identity = torch.cat([reference_pe(easy[:, slot], target, alpha) for slot in SOURCES], 1)
        if not loss_cfg.min_reprojection:
            identity = identity.mean(1, keepdim=True)
        noise = torch.randn(identity.shape, generator=generator)
        values, index = torch.cat([identity + 1e-5 * noise, reprojection], 1).min(1, keepdim=True)
        out[s] = (values.mean(), index >= identity.shape[1], depth)
    return out


def _compare(model_cfg: ModelConfig, loss_cfg: LossConfig, seed: int = 0) -> None:
    batch = _batch(seed)
    poses = _poses(batch)
    got_disps, ref_disps = _disps(seed + 1, model_cfg.scales), _disps(seed + 1, model_cfg.scales)
    got = multiscale_photometric(batch, got_disps, poses, model_cfg, loss_cfg, torch.Generator().manual_seed(7))
    ref = reference_photometric(batch, ref_disps, poses, model_cfg, loss_cfg, torch.Generator().manual_seed(7))
    assert list(got) == list(model_cfg.scales)
    for s in model_cfg.scales:
        (lp, mask, depth), (ref_lp, ref_mask, ref_depth) = got[s], ref[s]
        assert torch.allclose(lp, ref_lp, rtol=1e-5, atol=0), (s, float(lp), float(ref_lp))
        assert torch.allclose(depth, ref_depth, rtol=1e-6)
        if ref_mask is None:
            assert mask is None
        else:  # ties between identity and reprojection are broken by the same noise
            assert torch.equal(mask, ref_mask) and 0.05 < float(ref_mask.float().mean()) < 0.95
    sum(v[0] for v in got.values()).backward()
    sum(v[0] for v in ref.values()).backward()
    for s in model_cfg.scales:
        g, r = got_disps[s].grad, ref_disps[s].grad
        assert float((g - r).norm() / r.norm()) < 1e-4, s


def test_batched_photometric_loss_equals_the_per_scale_per_source_reference():
    _compare(ModelConfig(), LossConfig())


def test_batched_photometric_loss_equals_the_reference_without_min_reprojection_or_automask():
    _compare(ModelConfig(scales=(0, 2)), LossConfig(min_reprojection=False), seed=3)
    _compare(ModelConfig(scales=(0, 1, 3)), LossConfig(automask=False, ssim_alpha=0.5), seed=5)


def test_the_steps_total_loss_and_gradients_equal_the_reference_total():
    """Eq. 14 with the reference photometric terms: same total and same gradient on every disparity."""

    class FixedDisparities(torch.nn.Module):  # a depth net that outputs given disparities (gradients reach them)
        def __init__(self, disps):
            super().__init__()
            self.disps = torch.nn.ParameterDict({str(s): torch.nn.Parameter(d.detach().clone())
                                                 for s, d in disps.items()})

        def forward(self, image):
            return {int(s): d * (1 + 0 * image.mean()) for s, d in self.disps.items()}

    model_cfg, loss_cfg = ModelConfig(), LossConfig()
    batch, disps = _batch(11), _disps(12)
    net = FixedDisparities(disps)
    out = training_losses(batch, net, None, model_cfg, loss_cfg, "gt", torch.Generator().manual_seed(3), easy_net=net)
    out.loss.backward()
    ref_disps = {s: d.detach().clone().requires_grad_() for s, d in disps.items()}
    photometric = reference_photometric(batch, ref_disps, _poses(batch), model_cfg, loss_cfg,
                                        torch.Generator().manual_seed(3))
    total = 0
    target = batch["easy"][:, 0]
    for s in model_cfg.scales:
        image_s = target if s == 0 else F.interpolate(target, size=ref_disps[s].shape[-2:], mode="area")
        scaled, _ = disp_to_depth(ref_disps[s], model_cfg.min_depth, model_cfg.max_depth)
        scaled_easy, _ = disp_to_depth(disps[s].detach(), model_cfg.min_depth, model_cfg.max_depth)
        total = total + (loss_cfg.photometric_weight * photometric[s][0]
                         + loss_cfg.smoothness_weight / 2**s * edge_aware_smoothness(ref_disps[s], image_s)
                         + loss_cfg.sd_weight * self_distillation_loss(scaled, scaled_easy, batch["translated"]))
    total = total / len(model_cfg.scales)
    total.backward()
    assert abs(out.logs["total"] - float(total.detach())) <= 1e-5 * abs(float(total.detach()))
    for s in model_cfg.scales:
        g, r = net.disps[str(s)].grad, ref_disps[s].grad
        assert float((g - r).norm() / r.norm()) < 1e-4, s


def test_warp_all_is_every_source_warped_with_every_depth():
    batch = _batch(21)
    poses = _poses(batch)
    sources = torch.stack([batch["easy"][:, s] for s in SOURCES])
    transforms = torch.stack([poses[s] for s in SOURCES])
    depths = 1.0 + 20 * torch.rand(3, B, 1, H, W, generator=torch.Generator().manual_seed(22))
    got = warp_all(sources, depths, transforms, batch["K"], batch["inv_K"])
    assert got.shape == (3, len(SOURCES), B, 3, H, W)
    for i in range(3):
        for n, slot in enumerate(SOURCES):
            expected = warp(batch["easy"][:, slot], depths[i], poses[slot], batch["K"], batch["inv_K"])[0]
            assert torch.allclose(got[i, n], expected, atol=1e-6)

