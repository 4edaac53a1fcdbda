"""Schema of the ``model`` and ``pose`` sections: the depth network (paper §3.3) and the pose network.

Defaults are the paper's (ResNet-18, one GCPA module at the deepest decoder level, Eq. 13-15) and
Monodepth2's (decoder layout, disparity range, pose network). Where the paper is ambiguous the choice
is documented next to the field and next to the code (``pipeline/models/gcpa.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal, Optional

from pipeline.config.schema import ConfigError, FilePath, Positive, Range

#: channels of the deepest decoder level, where the prompt module sits (Monodepth2's num_ch_dec[4], both
#: ResNet depths; pipeline/models/depth_decoder.py asserts the same number)
DEEPEST_DECODER_CHANNELS = 256


@dataclass(frozen=True)
class ModelConfig:
    encoder_layers: Literal[18, 50] = 18  # ResNet depth of the depth encoder (paper Tables 1-2: R18 / R50)
    # torchvision ImageNet state_dict file (resnet18-f37072fd.pth); null: random init
    pretrained: Optional[FilePath] = None
    monodepth2_weights: Optional[FilePath] = None  # Monodepth2 folder (encoder.pth, depth.pth, pose*.pth) to start from
    # where the depth encoder of a training run starts: scratch = `pretrained` (or random init when null);
    # pretrained = the encoder of the dataset's pretrain stage (which itself starts from `pretrained`), fresh decoder
    init: Literal["scratch", "pretrained"] = "scratch"
    gcpa: bool = True  # a prompt module at the deepest decoder level (Eq. 15); false: the Monodepth2 baseline
    prompt: Literal["gcpa", "pgm_pim"] = "gcpa"  # gcpa (ours, Eq. 10-13) | pgm_pim (PromptIR, Table 4 row 1)
    cgpb: bool = True  # content-gated perception block on the prompts (Eq. 11); false: Table 4 row 2
    num_prompts: Annotated[int, Range(1, 64)] = 5  # N of P in R^{C x N x H x W}
    # stored prompt H, W (resized to the feature size): 1/32 of 256x512
    prompt_size: tuple[Annotated[int, Range(1, 256)], Annotated[int, Range(1, 256)]] = (8, 16)
    # k of the multi-head cross prompting attention (Eq. 12)
    heads: Annotated[int, Range(1, DEEPEST_DECODER_CHANNELS)] = 8
    ffn_expansion: Annotated[float, Range(0, 16, low_open=True)] = 2.66  # GDFN hidden width factor (Restormer)
    # PromptIR PGM prompt channels (~1.7M with 32x32 prompts, docs/reference/model.md §5)
    pgm_prompt_dim: Annotated[int, Range(1, 1024)] = 64
    pgm_prompt_len: Annotated[int, Range(1, 64)] = 5
    pgm_prompt_size: tuple[Annotated[int, Range(1, 256)], Annotated[int, Range(1, 256)]] = (32, 32)
    upsample: Literal["nearest", "bilinear"] = "nearest"  # Monodepth2 code: nearest; the paper's Eq. 15 text: bilinear
    scales: tuple[Annotated[int, Range(0, 3)], ...] = (0, 1, 2, 3)  # disparity outputs at 1/2^s
    min_depth: Positive = 0.1  # disp_to_depth range (Monodepth2)
    max_depth: Annotated[float, Range(0, 1000, low_open=True)] = 100.0
    # disparity-head bias so the untrained net predicts ~this depth; null: default
    init_depth_m: Optional[Positive] = 10.0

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
        if self.init == "pretrained" and self.monodepth2_weights is not None:
            raise ConfigError("model.init: pretrained and model.monodepth2_weights both give the encoder's starting "
                              "weights; set monodepth2_weights to null or init to scratch")
        if DEEPEST_DECODER_CHANNELS % self.heads:
            raise ConfigError(f"model.heads: {self.heads} must divide the prompt level's {DEEPEST_DECODER_CHANNELS} "
                              "channels (1, 2, 4, 8, ...)")
        if (DEEPEST_DECODER_CHANNELS + self.pgm_prompt_dim) % self.heads:
            raise ConfigError(f"model: heads {self.heads} must divide {DEEPEST_DECODER_CHANNELS} + pgm_prompt_dim "
                              f"{self.pgm_prompt_dim} (the PGM+PIM block's channels)")

    @property
    def prompt_module(self) -> Optional[str]:
        """``"gcpa"``, ``"pgm_pim"`` or None (baseline decoder)."""
        return self.prompt if self.gcpa else None


@dataclass(frozen=True)
class PoseConfig:
    source: Literal["learned", "gt"] = "learned"  # learned: Monodepth2 pose net | gt: dataset poses (VO/INS/ego)
    encoder_layers: Literal[18, 50] = 18
    pretrained: Optional[FilePath] = None  # torchvision ImageNet file; conv1 is repeated over the 2 frames and halved
    output_scale: Annotated[float, Range(0, 10, low_open=True)] = 0.01  # Monodepth2's 0.01 on the pose decoder output
    # null: output_scale; metric scale (~1) lets velocity supervision
    translation_scale: Optional[Annotated[float, Range(0, 10, low_open=True)]] = None
    # reach per-frame motions of ~1 m in few steps (with 0.01 the last conv must output ~100)
    identity_init: bool = True  # last pose conv scaled by IDENTITY_INIT_SCALE: ~no motion before training

    def __post_init__(self) -> None:
        if self.output_scale <= 0:
            raise ConfigError("pose.output_scale must be > 0")
