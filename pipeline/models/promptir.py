"""The PromptIR prompt module (PGM + PIM), the paper's Table 4 row 1 alternative to GCPA.

Facts from ``docs/reference/model.md`` §2 (Restormer) and §3 (PromptIR ``net/model.py``), written here
from those facts:

* :class:`MDTA`: Restormer's multi-Dconv head "transposed" attention: 1x1 conv C->3C, depth-wise 3x3, split
  into q, k, v of (B, heads, C/heads, HW); q and k L2-normalised along HW; softmax((q k^T) * temperature) is a
  (C/heads x C/heads) channel attention; out = attn v, then a 1x1 projection. 4C^2 + 27C + heads parameters.
* :class:`TransformerBlock`: x + MDTA(LN x), then + GDFN(LN x) (pre-norm, WithBias LN, no conv bias).
* :class:`PromptGenBlock` (PGM): ``prompt_len`` learnable prompts (uniform [0, 1) init) mixed by
  softmax(Linear(mean_HW x)), resized bilinearly to the feature size, then a 3x3 conv.
* :class:`PGMPIM`: PGM on the feature, PIM = cat([F, prompt]) -> TransformerBlock(C + C_p) -> 1x1 conv back to
  C (no residual around it, as PromptIR's decoder). With C = 256, C_p = 64, 5 prompts of 32x32 and 8 heads:
  **1,699,555** parameters (docs/reference/model.md §5). The paper's Table 4 does not give the heads: ``model.heads`` is
  used.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.config.model import ModelConfig
from pipeline.models.gcpa import GDFN, LayerNorm2d, count, dwconv2d


class MDTA(nn.Module):
    """Restormer's multi-Dconv head transposed attention (bias-free)."""

    def __init__(self, channels: int, heads: int) -> None:
        super().__init__()
        if channels % heads:
            raise ValueError(f"MDTA: channels ({channels}) must be divisible by heads ({heads})")
        self.heads = heads
        self.temperature = nn.Parameter(torch.ones(heads, 1, 1))
        self.qkv = nn.Conv2d(channels, 3 * channels, 1, bias=False)
        self.qkv_dwconv = dwconv2d(3 * channels)
        self.project_out = nn.Conv2d(channels, channels, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        q, k, v = (t.reshape(b, self.heads, c // self.heads, h * w) for t in self.qkv_dwconv(self.qkv(x)).chunk(3, 1))
        q, k = F.normalize(q, dim=-1), F.normalize(k, dim=-1)
        attn = torch.softmax((q @ k.transpose(-2, -1)) * self.temperature, dim=-1)
        return self.project_out((attn @ v).reshape(b, c, h, w))


class TransformerBlock(nn.Module):
    """Restormer transformer block: pre-norm MDTA and GDFN, each with a residual."""

    def __init__(self, channels: int, heads: int, expansion: float) -> None:
        super().__init__()
        self.norm1 = LayerNorm2d(channels)
        self.attn = MDTA(channels, heads)
        self.norm2 = LayerNorm2d(channels)
        self.ffn = GDFN(channels, expansion)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.ffn(self.norm2(x))


class PromptGenBlock(nn.Module):
    """PromptIR's prompt generation module: an input-conditioned mix of ``prompt_len`` learnable prompts."""

    def __init__(self, prompt_dim: int, prompt_len: int, prompt_size: tuple[int, int], lin_dim: int) -> None:
        super().__init__()
        self.prompt_param = nn.Parameter(torch.rand(1, prompt_len, prompt_dim, *prompt_size))
        self.linear_layer = nn.Linear(lin_dim, prompt_len)
        self.conv3x3 = nn.Conv2d(prompt_dim, prompt_dim, 3, padding=1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, lin_dim, H, W) -> (B, prompt_dim, H, W)
        weights = torch.softmax(self.linear_layer(x.mean(dim=(-2, -1))), dim=1)  # (B, prompt_len)
        prompt = (weights[:, :, None, None, None] * self.prompt_param).sum(dim=1)
        prompt = F.interpolate(prompt, size=tuple(x.shape[-2:]), mode="bilinear", align_corners=False)
        return self.conv3x3(prompt)


class PGMPIM(nn.Module):
    """PGM + PIM at one decoder level: F (B, C, H, W) -> (B, C, H, W)."""

    def __init__(self, channels: int, cfg: ModelConfig) -> None:
        super().__init__()
        width = channels + cfg.pgm_prompt_dim
        self.pgm = PromptGenBlock(cfg.pgm_prompt_dim, cfg.pgm_prompt_len, cfg.pgm_prompt_size, channels)
        self.block = TransformerBlock(width, cfg.heads, cfg.ffn_expansion)
        self.reduce = nn.Conv2d(width, channels, 1, bias=False)

    def prompt_parameter(self) -> nn.Parameter:
        """The learnable prompts, (1, prompt_len, prompt_dim, h, w)."""
        return self.pgm.prompt_param

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.reduce(self.block(torch.cat([x, self.pgm(x)], dim=1)))

    def parameter_breakdown(self) -> dict[str, int]:
        return {"pgm": count(self.pgm), "transformer_block": count(self.block), "reduce": count(self.reduce)}
