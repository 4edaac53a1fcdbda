"""Schema of the ``loss`` section (paper Eq. 2-3, 7-9, 14, 16; Monodepth2 defaults)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from pipeline.config.schema import ConfigError, NonNegative, NonNegativeInt, Probability, Range


@dataclass(frozen=True)
class LossConfig:
    photometric_weight: NonNegative = 1.0  # lambda_p (Eq. 14)
    sd_weight: NonNegative = 4.0  # lambda_sd: self-distillation (Eq. 9); 0 switches L_sd off (Table 3)
    smoothness_weight: NonNegative = 0.001  # lambda_smooth, divided by 2^s per scale as in Monodepth2
    velocity_weight: NonNegative = 0.0  # weak velocity supervision (the paper's "v" rows); 0 = off
    velocity_start_step: NonNegativeInt = 0  # the velocity term joins the loss at this step (0: from the start)
    # Over this many steps from velocity_start_step the term's weight grows linearly from 0 to velocity_weight
    # (0: the full weight at once). A strong term switched on at once fixes |t| before the direction forms.
    velocity_ramp_steps: NonNegativeInt = 0
    ssim_alpha: Probability = 0.85  # alpha of pe (Eq. 3)
    automask: bool = True  # Monodepth2 auto-masking of static pixels
    min_reprojection: bool = True  # per-pixel minimum over sources (Eq. 2); false: average
    sd_norm: Literal["mse", "l1"] = "mse"  # Eq. 9 ||1/D^h - 1/D^e||_2 read as the per-pixel mean squared error
    # Divide each branch's disparity by its own per-image mean before Eq. 9 (as the smoothness term does,
    # Monodepth2): L_sd then has no gradient along the global depth scale, which learned poses leave free
    # (alone not enough to keep the learned-pose regime from collapsing: reports/bench_selfsup.md, R8).
    sd_mean_normalised: bool = False
    # The easy branch's network (pipeline/train/teacher.py): self = the depth net itself (the paper); ema = an
    # exponential moving average of it with this decay (stable with learned poses)
    sd_teacher: Literal["self", "ema"] = "self"
    sd_teacher_decay: Annotated[float, Range(0, 1, high_open=True)] = 0.99
    # BatchNorm in the easy (teacher) pass: batch = it normalises with the easy batch's own statistics and
    # leaves every running statistic and counter untouched (no side effect on the evaluated model);
    # update = it also updates the running statistics, as a plain train-mode forward does (the running
    # statistics then drift towards day images whenever L_sd is on; kept for that comparison)
    sd_easy_batchnorm: Literal["batch", "update"] = "batch"

    def __post_init__(self) -> None:
        for name in ("photometric_weight", "sd_weight", "smoothness_weight", "velocity_weight"):
            if getattr(self, name) < 0:
                raise ConfigError(f"loss.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("velocity_start_step", "velocity_ramp_steps"):
            if getattr(self, name) < 0:
                raise ConfigError(f"loss.{name} must be >= 0, got {getattr(self, name)}")
        if self.sd_teacher not in ("self", "ema"):
            raise ConfigError(f"loss.sd_teacher must be 'self' or 'ema', got {self.sd_teacher!r}")
        if not 0 <= self.sd_teacher_decay < 1:
            raise ConfigError(f"loss.sd_teacher_decay must be in [0, 1), got {self.sd_teacher_decay}")
        if not 0 <= self.ssim_alpha <= 1:
            raise ConfigError(f"loss.ssim_alpha must be in [0, 1], got {self.ssim_alpha}")

    def velocity_weight_at(self, step: int) -> float:
        """The velocity term's weight at ``step`` (steps taken before this one): 0 before
        ``velocity_start_step``, then a linear ramp over ``velocity_ramp_steps`` up to ``velocity_weight``."""
        if step < self.velocity_start_step:
            return 0.0
        if self.velocity_ramp_steps == 0:
            return self.velocity_weight
        return self.velocity_weight * min(1.0, (step - self.velocity_start_step + 1) / self.velocity_ramp_steps)
