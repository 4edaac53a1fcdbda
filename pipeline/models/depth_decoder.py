"""The prompting-based depth decoder (paper §3.3.2, Eq. 15): Monodepth2's decoder plus one prompt module.

Layout (``docs/reference/model.md`` §1.2, Monodepth2 networks/depth_decoder.py and layers.py; written from
those facts): ``num_ch_dec = [16, 32, 64, 128, 256]``; for i = 4..0: x = ConvBlock(upconv, i, 0)(x); x = up(x);
x = cat([x, f_{i-1}]) for i > 0; x = ConvBlock(upconv, i, 1)(x); disp_i = sigmoid(Conv3x3(dispconv, i)(x)) for
i in ``scales``. ``ConvBlock`` = Conv3x3 + ELU and ``Conv3x3`` = ReflectionPad2d(1) + Conv2d(3x3, bias).
The convs live in one ``ModuleList`` ``decoder`` in insertion order (upconv (4,0), (4,1), ..., (0,1), then
dispconv per scale), so keys are ``decoder.{0..9}.conv.conv.*`` and ``decoder.{10..13}.conv.*`` as in a
Monodepth2 ``depth.pth`` (R18: 3,152,724 parameters, R50: 9,014,100).

Eq. 15 (the decoder equation; numbering as in the rest of the project, see ``gcpa.py``):
X_{N-1} = C([U(GCPA(C(F_N), P)), F_{N-1}]): the prompt module (``prompt``, a separate attribute so a
Monodepth2 ``depth.pth`` loads with only ``prompt.*`` missing) acts on the output of upconv(4, 0), 256 channels
at 1/32, before the upsampling. U is nearest by default as Monodepth2's code (the paper's text says bilinear;
``model.upsample``).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.config.model import ModelConfig
from pipeline.models.gcpa import GCPA
from pipeline.models.promptir import PGMPIM

#: decoder widths per level (Monodepth2 depth_decoder.py)
NUM_CH_DEC = (16, 32, 64, 128, 256)
#: the prompt module sits at the deepest level, after upconv(4, 0) (Eq. 15)
PROMPT_LEVEL = len(NUM_CH_DEC) - 1
#: the untrained disparity head: weights scaled by this so the bias sets the initial depth (our choice)
INIT_WEIGHT_SCALE = 0.1
#: upsampling factor between levels
UPSAMPLE_FACTOR = 2


class Conv3x3(nn.Module):
    """Reflection-padded 3x3 conv with bias (the conv is at ``.conv``)."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(cin, cout, 3, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(self.pad(x))


class ConvBlock(nn.Module):
    """Conv3x3 followed by ELU (the paper's C)."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv = Conv3x3(cin, cout)
        self.nonlin = nn.ELU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.nonlin(self.conv(x))


def build_prompt_module(kind: Optional[str], channels: int, cfg: ModelConfig) -> Optional[nn.Module]:
    """``"gcpa"`` -> :class:`GCPA`, ``"pgm_pim"`` -> :class:`PGMPIM`, None -> no prompt module."""
    if kind is None:
        return None
    if kind == "gcpa":
        return GCPA(channels, cfg)
    if kind == "pgm_pim":
        return PGMPIM(channels, cfg)
    raise ValueError(f"unknown prompt module {kind!r} (expected gcpa | pgm_pim)")


def init_disparity_bias(min_depth: float, max_depth: float, depth: float) -> float:
    """The pre-sigmoid value whose disparity maps to ``depth`` through disp_to_depth (docs/reference/model.md §1.4).

    scaled = 1/max + (1/min - 1/max) * disp = 1/depth  =>  disp = (1/depth - 1/max) / (1/min - 1/max).
    """
    disp = (1.0 / depth - 1.0 / max_depth) / (1.0 / min_depth - 1.0 / max_depth)
    return math.log(disp / (1.0 - disp))


class DepthDecoder(nn.Module):
    """Encoder features (5 maps, 1/2 .. 1/32) -> ``{scale: disparity in (0, 1), (B, 1, H/2^s, W/2^s)}``."""

    def __init__(self, num_ch_enc: Sequence[int], cfg: ModelConfig) -> None:
        super().__init__()
        self.num_ch_enc = list(num_ch_enc)
        self.scales = tuple(cfg.scales)
        self.upsample_mode = cfg.upsample
        convs: list[nn.Module] = []
        for i in range(PROMPT_LEVEL, -1, -1):
            cin = self.num_ch_enc[-1] if i == PROMPT_LEVEL else NUM_CH_DEC[i + 1]
            convs.append(ConvBlock(cin, NUM_CH_DEC[i]))  # (upconv, i, 0)
            cin = NUM_CH_DEC[i] + (self.num_ch_enc[i - 1] if i > 0 else 0)
            convs.append(ConvBlock(cin, NUM_CH_DEC[i]))  # (upconv, i, 1)
        convs += [Conv3x3(NUM_CH_DEC[s], 1) for s in self.scales]  # (dispconv, s)
        self.decoder = nn.ModuleList(convs)
        self.prompt = build_prompt_module(cfg.prompt_module, NUM_CH_DEC[PROMPT_LEVEL], cfg)
        if cfg.init_depth_m is not None:
            bias = init_disparity_bias(cfg.min_depth, cfg.max_depth, cfg.init_depth_m)
            with torch.no_grad():
                for s in self.scales:
                    head = self.dispconv(s).conv
                    head.weight.mul_(INIT_WEIGHT_SCALE)
                    head.bias.fill_(bias)

    def upconv(self, i: int, j: int) -> ConvBlock:
        """Monodepth2's ``convs[("upconv", i, j)]``."""
        return self.decoder[2 * (PROMPT_LEVEL - i) + j]

    def dispconv(self, s: int) -> Conv3x3:
        """Monodepth2's ``convs[("dispconv", s)]``."""
        return self.decoder[2 * (PROMPT_LEVEL + 1) + self.scales.index(s)]

    def _up(self, x: torch.Tensor) -> torch.Tensor:
        if self.upsample_mode == "nearest":
            return F.interpolate(x, scale_factor=UPSAMPLE_FACTOR, mode="nearest")
        return F.interpolate(x, scale_factor=UPSAMPLE_FACTOR, mode=self.upsample_mode, align_corners=False)

    def forward(self, features: Sequence[torch.Tensor]) -> dict[int, torch.Tensor]:
        outputs = {}
        x = features[-1]
        for i in range(PROMPT_LEVEL, -1, -1):
            x = self.upconv(i, 0)(x)
            if i == PROMPT_LEVEL and self.prompt is not None:
                x = self.prompt(x)  # Eq. 15: GCPA(C(F_N), P)
            x = self._up(x)
            if i > 0:
                x = torch.cat([x, features[i - 1]], dim=1)
            x = self.upconv(i, 1)(x)
            if i in self.scales:
                outputs[i] = torch.sigmoid(self.dispconv(i)(x))
        return outputs
