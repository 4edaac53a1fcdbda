"""One training step's losses (paper §3.2.2 and §3.4): the siamese pass and Eq. 14.

- The hard view ``I^h_t`` goes through the depth net with gradients; the easy view ``I^e_t`` through
  the same net without (``torch.no_grad``, §3.2.2: "the easy branch ... does not require gradient
  computation"), only when L_sd is on and the batch holds a translated sample. By default that pass
  leaves BatchNorm's running statistics untouched (``loss.sd_easy_batchnorm: batch``): otherwise switching
  L_sd on would also move the evaluated model's statistics towards the easy (day) batches.
- Photometric loss: :func:`multiscale_photometric`, the values of the per-scale, per-source procedure below
  with the work shared between scales and sources (tests/test_step_speed_equivalence.py holds the plain
  version it is checked against).
- Poses ``T_{t->t'}`` come from the easy target and source frames (§3.2.2): the Monodepth2 pose net on
  the jittered easy frames (pairs in time order; the source-before-target transform is inverted), or
  the dataset's poses when ``pose.source: gt``.
- Photometric loss (Eq. 7-8 with Eq. 2-3): the un-jittered easy sources are warped into the target
  with the hard-view depth, every scale's disparity upsampled bilinearly to the full input size
  (Monodepth2), per-pixel minimum over sources and auto-masking.
- L_sd (Eq. 9) between the scaled disparities (1/D) of the hard and easy branch at every scale, for
  translated samples only. Smoothness (Eq. 16) on the native-resolution disparity of scale s with the
  easy target at that scale, weighted lambda_smooth / 2^s (Monodepth2).
- Eq. 14: ``L = 1/S sum_s (lp L_p^s + lsd L_sd^s + lsmooth L_smooth^s)``, plus the weak velocity term
  ``lv |‖t‖ - v dt|`` once per step when ``loss.velocity_weight > 0`` and the pose is learned, from step
  ``loss.velocity_start_step`` on (before it the term is logged but not added: the learned-pose runs found that a
  term on from step 0 grows ``|t|`` along the untrained net's direction, which then stays ~40° off), its
  weight ramped up linearly over ``loss.velocity_ramp_steps``.
- With ``diagnose`` (the loop asks on the steps it logs) the prompt selection of the hard pass's GCPA
  module is added to the logs under ``prompt/`` (:mod:`pipeline.models.prompt_diagnostics`: entropy, top
  weight, scale, the prompt path's variation across the batch); observing changes nothing computed, and
  a net without GCPA (baseline decoder, PGM+PIM) logs none of them.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from pipeline.config import LossConfig, ModelConfig
from pipeline.geometry.pose_errors import mean_errors, pose_errors
from pipeline.geometry.warp import disp_to_depth, relative_pose, transformation_from_parameters, warp_all
from pipeline.losses import (
    edge_aware_smoothness,
    local_statistics,
    photometric_errors,
    select_reprojection,
    self_distillation_loss,
    velocity_loss,
)
from pipeline.models.prompt_diagnostics import LOG_GROUP as PROMPT_GROUP
from pipeline.models.prompt_diagnostics import recording, step_logs
from pipeline.train.teacher import batch_statistics_only

#: source slots of a sample: index into the (target, prev, next) stack -> Monodepth2 frame id
SOURCES = {1: -1, 2: 1}
#: log groups that are diagnostics, not loss terms (the loop logs them under their own names)
DIAGNOSTIC_GROUPS = ("pose", "depth", "automask", PROMPT_GROUP)
#: the depth head's sigmoid counts as saturated beyond these: s(1 - s) < 1 % of its maximum 1/4 (with
#: depth in [0.1, 100] m: nearer than 0.1003 m or farther than ~36 m)
SIGMOID_SATURATED = (0.0025, 0.9975)


@dataclass
class StepOutput:
    loss: torch.Tensor
    logs: dict[str, float]
    disp: torch.Tensor  # (B, 1, H, W) hard-view disparity at scale 0 (for previews)


def source_poses(batch: dict, pose_net, pose_source: str) -> tuple[dict[int, torch.Tensor], list[torch.Tensor]]:
    """``{slot: T_source_target (B, 4, 4)}`` and the predicted translations (learned pose only)."""
    if pose_source == "gt":
        t_world = batch["T_world_cam"]
        return {s: relative_pose(t_world[:, 0], t_world[:, s]).float() for s in SOURCES}, []
    frames = batch["easy_aug"]
    # Monodepth2 pairing: (source, target) inverted for a source before the target, (target, source)
    # otherwise. Both pairs go through the pose net in one call (one forward per step, as DDP requires).
    firsts = [frames[:, s] if frame_id < 0 else frames[:, 0] for s, frame_id in SOURCES.items()]
    seconds = [frames[:, 0] if frame_id < 0 else frames[:, s] for s, frame_id in SOURCES.items()]
    axisangles, translations_all = pose_net(torch.cat(firsts), torch.cat(seconds))
    out, translations = {}, []
    for (s, frame_id), axisangle, translation in zip(
        SOURCES.items(), axisangles.chunk(len(SOURCES)), translations_all.chunk(len(SOURCES))
    ):
        out[s] = transformation_from_parameters(axisangle.float(), translation.float(), invert=frame_id < 0)
        translations.append(translation.float())
    return out, translations


def training_losses(
    batch: dict,
    depth_net,
    pose_net,
    model_cfg: ModelConfig,
    loss_cfg: LossConfig,
    pose_source: str,
    generator: torch.Generator | None = None,
    easy_net=None,
    step: int = 0,
    diagnose: bool = False,
) -> StepOutput:
    """The total loss of one batch (already on the device). ``easy_net``: the module to run the easy
    branch with (the unwrapped net under DDP); defaults to ``depth_net``. ``step``: the number of steps taken
    before this one (schedules the velocity term: ``LossConfig.velocity_weight_at``). ``diagnose``: also log
    the GCPA prompt figures of the hard pass (module docstring)."""
    easy = batch["easy"]
    target = easy[:, 0]
    translated = batch["translated"]
    with recording(depth_net, enabled=diagnose) as prompt_recorder:
        disps = depth_net(batch["hard"])
    use_sd = loss_cfg.sd_weight > 0 and bool(translated.any())
    easy_disps = None
    if use_sd:
        teacher = easy_net if easy_net is not None else depth_net
        stats = batch_statistics_only(teacher) if loss_cfg.sd_easy_batchnorm == "batch" else nullcontext(teacher)
        with torch.no_grad(), stats:
            easy_disps = teacher(batch["easy_aug"][:, 0])
    poses, translations = source_poses(batch, pose_net, pose_source)
    logs: dict[str, float] = step_logs(prompt_recorder)
    if pose_source != "gt" and "T_world_cam" in batch:
        logs |= learned_pose_diagnostics(poses, batch["T_world_cam"])
    photometric = multiscale_photometric(batch, disps, poses, model_cfg, loss_cfg, generator)
    total = torch.zeros((), device=easy.device)
    for s in model_cfg.scales:
        disp = disps[s].float()
        lp, mask, depth = photometric[s]
        image_s = target if s == 0 else F.interpolate(target, size=disp.shape[-2:], mode="area")
        smooth = edge_aware_smoothness(disp, image_s)
        term = loss_cfg.photometric_weight * lp + loss_cfg.smoothness_weight / (2**s) * smooth
        logs[f"photometric/{s}"] = float(lp.detach())
        if s == 0:
            logs |= depth_diagnostics(disps[0].detach(), depth.detach(), mask)
        logs[f"smoothness/{s}"] = float(smooth.detach())
        if use_sd:
            scaled_h, _ = disp_to_depth(disp, model_cfg.min_depth, model_cfg.max_depth)
            scaled_e, _ = disp_to_depth(easy_disps[s].float(), model_cfg.min_depth, model_cfg.max_depth)
            sd = self_distillation_loss(
                scaled_h, scaled_e, translated, loss_cfg.sd_norm, mean_normalised=loss_cfg.sd_mean_normalised
            )
            term = term + loss_cfg.sd_weight * sd
            logs[f"distillation/{s}"] = float(sd.detach())
        total = total + term
    total = total / len(model_cfg.scales)
    if loss_cfg.velocity_weight > 0 and translations:
        targets = batch["translation_m"]
        vel = sum(velocity_loss(t, targets[:, i]) for i, t in enumerate(translations)) / len(translations)
        weight = loss_cfg.velocity_weight_at(step)
        if weight > 0:
            total = total + weight * vel
        logs["velocity"] = float(vel.detach())
        logs["velocity_weight"] = weight
        logs["translation_m"] = float(torch.stack([t.norm(dim=1) for t in translations]).mean().detach())
    logs["total"] = float(total.detach())
    return StepOutput(total, logs, disps[0].detach())


def multiscale_photometric(
    batch: dict, disps: dict, poses: dict[int, torch.Tensor], model_cfg: ModelConfig, loss_cfg: LossConfig,
    generator: torch.Generator | None,
) -> dict[int, tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]]:
    """``{scale: (L_p, automask, full-size depth)}`` of Eq. 8 at every decoder scale (module docstring).

    The values of a per-scale, per-source loop, computed with less work: every scale's upsampled depth and
    every source go through one :func:`warp_all`; the target's SSIM statistics and the identity errors of
    auto-masking (neither depends on the depth) are computed once per step, not per scale and source. The
    SSIM runs scale by scale (the two sources together): one call for all scales would be slower on CPU,
    its intermediates no longer fitting the cache. The identity noise is drawn scale by scale, in order."""
    easy, alpha = batch["easy"], loss_cfg.ssim_alpha
    target, size = easy[:, 0], easy.shape[-2:]
    sources = torch.stack([easy[:, s] for s in SOURCES])  # (K, B, 3, H, W)
    reference = local_statistics(target)
    identity = None
    if loss_cfg.automask:
        identity = photometric_errors(sources, target, alpha, reference)[:, :, 0].transpose(0, 1)  # (B, K, H, W)
    full = torch.stack([_at_size(disps[s].float(), size) for s in model_cfg.scales])  # (S, B, 1, H, W)
    _, depths = disp_to_depth(full, model_cfg.min_depth, model_cfg.max_depth)
    transforms = torch.stack([poses[slot] for slot in SOURCES])  # (K, B, 4, 4)
    warped = warp_all(sources, depths, transforms, batch["K"], batch["inv_K"])  # (S, K, B, 3, H, W)
    out = {}
    for s, warped_s, depth in zip(model_cfg.scales, warped.unbind(0), depths.unbind(0)):
        reprojection = photometric_errors(warped_s, target, alpha, reference)[:, :, 0].transpose(0, 1)
        lp, mask, _ = select_reprojection(reprojection, identity, loss_cfg.min_reprojection, generator=generator)
        out[s] = (lp, mask, depth)
    return out


def _at_size(disp: torch.Tensor, size: torch.Size) -> torch.Tensor:
    """``disp`` upsampled bilinearly to ``size`` (Monodepth2); a map already at that size as it is (the same
    values: bilinear resampling onto the same grid is the identity)."""
    if disp.shape[-2:] == size:
        return disp
    return F.interpolate(disp, size=tuple(size), mode="bilinear", align_corners=False)


def learned_pose_diagnostics(poses: dict[int, torch.Tensor], t_world: torch.Tensor) -> dict[str, float]:
    """Means over the batch's pairs of the learned transforms' errors against the dataset poses (logged to
    dvclive: does pose learn?). Translation errors are in the model's units (metres only with velocity)."""
    with torch.no_grad():
        errs = [pose_errors(poses[s].detach(), relative_pose(t_world[:, 0], t_world[:, s])) for s in SOURCES]
    return {f"pose/{k}": v for k, v in mean_errors(errs).items() if v is not None}


def depth_diagnostics(disp: torch.Tensor, depth: torch.Tensor, automask: torch.Tensor | None) -> dict[str, float]:
    """Scale-0 state of the depth head: median depth, the share of pixels whose sigmoid is saturated at
    either bound (no gradient: the learned-pose collapse), and the share of pixels the auto-mask keeps."""
    disp = disp.float()
    out = {
        "depth/median": float(depth.float().median()),
        "depth/saturated_near": float((disp > SIGMOID_SATURATED[1]).float().mean()),
        "depth/saturated_far": float((disp < SIGMOID_SATURATED[0]).float().mean()),
    }
    if automask is not None:
        out["automask/reprojection_fraction"] = float(automask.float().mean())
    return out
