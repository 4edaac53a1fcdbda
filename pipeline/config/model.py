"""Schema of the ``model`` and ``pose`` sections: the depth network (paper §3.3) and the pose network.

Defaults are the paper's (ResNet-18, one GCPA module at the deepest decoder level, Eq. 13-15) and
Monodepth2's (decoder layout, disparity range, pose network). Where the paper is ambiguous the choice
is documented next to the field and next to the code (``pipeline/models/gcpa.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional

from pipeline.config.schema import ConfigError


@dataclass(frozen=True)
class ModelConfig:
    encoder_layers: Literal[18, 50] = 18  # ResNet depth of the depth encoder (paper Tables 1-2: R18 / R50)
    pretrained: Optional[str] = None  # torchvision ImageNet state_dict file (resnet18-f37072fd.pth); null: random init
    monodepth2_weights: Optional[str] = None  # Monodepth2 folder (encoder.pth, depth.pth, pose*.pth) to start from
    gcpa: bool = True  # a prompt module at the deepest decoder level (Eq. 15); false: the Monodepth2 baseline
    prompt: Literal["gcpa", "pgm_pim"] = "gcpa"  # gcpa (ours, Eq. 10-13) | pgm_pim (PromptIR, Table 4 row 1)
    cgpb: bool = True  # content-gated perception block on the prompts (Eq. 11); false: Table 4 row 2
    num_prompts: int = 5  # N of P in R^{C x N x H x W}
    prompt_size: tuple[int, int] = (8, 16)  # stored prompt H, W (resized to the feature size): 1/32 of 256x512
    heads: int = 8  # k of the multi-head cross prompting attention (Eq. 12)
    ffn_expansion: float = 2.66  # GDFN hidden width factor (Restormer)
    pgm_prompt_dim: int = 64  # PromptIR PGM prompt channels (~1.7M with 32x32 prompts, models.md §5)
    pgm_prompt_len: int = 5
    pgm_prompt_size: tuple[int, int] = (32, 32)
    upsample: Literal["nearest", "bilinear"] = "nearest"  # Monodepth2 code: nearest; the paper's Eq. 15 text: bilinear
    scales: tuple[int, ...] = (0, 1, 2, 3)  # disparity outputs at 1/2^s
    min_depth: float = 0.1  # disp_to_depth range (Monodepth2)
    max_depth: float = 100.0
    init_depth_m: Optional[float] = 10.0  # disparity-head bias so the untrained net predicts ~this depth; null: default

    def __post_init__(self) -> None:
        if self.num_prompts < 1 or self.heads < 1 or self.pgm_prompt_len < 1 or self.pgm_prompt_dim < 1:
            raise ConfigError("model: num_prompts, heads, pgm_prompt_len and pgm_prompt_dim must be >= 1")
        if min(self.prompt_size) < 1 or min(self.pgm_prompt_size) < 1:
            raise ConfigError("model: prompt sizes must be >= 1")
        if not 0 < self.min_depth < self.max_depth:
            raise ConfigError(f"model: need 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}")
        scales = list(self.scales)
        if not scales or sorted(set(scales)) != scales or scales[0] != 0 or scales[-1] > 3:
            raise ConfigError(f"model.scales: expected increasing scales from 0 within 0..3, got {list(self.scales)}")
        if self.init_depth_m is not None and not self.min_depth < self.init_depth_m < self.max_depth:
            raise ConfigError(f"model.init_depth_m: must lie in ({self.min_depth}, {self.max_depth}) or be null")
        if self.ffn_expansion <= 0:
            raise ConfigError("model.ffn_expansion must be > 0")

    @property
    def prompt_module(self) -> Optional[str]:
        """``"gcpa"``, ``"pgm_pim"`` or None (baseline decoder)."""
        return self.prompt if self.gcpa else None


@dataclass(frozen=True)
class PoseConfig:
    source: Literal["learned", "gt"] = "learned"  # learned: Monodepth2 pose net | gt: dataset poses (VO/INS/ego)
    encoder_layers: Literal[18, 50] = 18
    pretrained: Optional[str] = None  # torchvision ImageNet file; conv1 is repeated over the 2 frames and halved
    output_scale: float = 0.01  # Monodepth2's 0.01 on the pose decoder output
    translation_scale: Optional[float] = None  # null: output_scale; metric scale (~1) lets velocity supervision
    # reach per-frame motions of ~1 m in few steps (with 0.01 the last conv must output ~100)
    identity_init: bool = True  # last pose conv scaled by IDENTITY_INIT_SCALE: ~no motion before training

    def __post_init__(self) -> None:
        if self.output_scale <= 0:
            raise ConfigError("pose.output_scale must be > 0")
