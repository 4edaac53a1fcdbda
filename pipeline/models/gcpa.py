"""Gated Cross Prompting Attention (GCPA), the paper's prompt module (§3.3.1, Eq. 10-13, Fig. 3).

Equation numbers count the Q/K/V projections as one equation (Eq. 10), so CGPB is Eq. 11, the cross prompting
attention Eq. 12 and the GDFN Eq. 13 (LaTeX's align in the paper source would number Q, K, V separately).

Inputs: the image feature F (B, C, H, W) and the learnable prompts P (C, N, Hp, Wp). Reading of the paper
(choices it leaves open are marked *):

* P is an ``nn.Parameter`` of shape (1, C, N, Hp, Wp), initialised uniform in [0, 1) (*; ``torch.rand``, as
  PromptIR's PromptGenBlock, docs/reference/model.md §3). At forward it is resized bilinearly (align_corners=False) to
  the feature's H, W (*; the paper stores P at the feature size; resizing lets any input resolution run) and
  broadcast over the batch.
* CGPB (Eq. 11): P~ = Conv1x1x1(IN(DWConv1x3x3(P))) * sigmoid(Conv1x1x1(F)) + P; the gate is F seen as a
  (B, C, 1, H, W) volume, broadcast over the N prompts. IN has no affine parameters (*).
* Q = DWConv3x3(Conv1x1(LN(F))); K, V = split(DWConv3d1x3x3(Conv3d1x1x1 C->2C (LN(P~)))) (Eq. 10). With
  ``cgpb: false`` P~ = P (Table 4, row 2).
* Cross prompting attention (Eq. 12), k heads of C_k = C/k channels: q (B, k, 1, C_k HW), k and v (B, k, N, C_k HW).
  q and k are L2-normalised along the last axis (*, as Restormer's MDTA / XCA, which the paper cites for tau),
  logits = q k^T * tau with tau = ``nn.Parameter(ones(k, 1, 1))`` (*; the paper writes /tau, the cited code
  multiplies; the two are the same learnable scale), softmax over the N prompts, out = attn v -> (B, C, H, W),
  then a 1x1 projection and the residual F: F~ = Conv1x1(...) + F.
* Eq. 13 F^ = GDFN(F~) is read as Restormer's pre-norm residual F^ = F~ + GDFN(LN(F~)) (*; Fig. 3 shows the
  GDFN of Restormer's transformer block, whose output is added back).
* Convs have no bias, LayerNorms are Restormer's ``WithBias`` variant (*, Restormer defaults, docs/reference/model.md
  §2).

Parameter count (docs/reference/model.md §5) at C=256, e=2.66, k=8: N C Hp Wp + 6C^2 + 42C + k + 3hC + 18h with
h = int(eC); N=5 with 8x16 prompts: 1,102,296 (N=3: 1,036,760; without CGPB: 968,920).
"""

from __future__ import annotations

from typing import Callable, Optional

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.config.model import ModelConfig

#: Restormer LayerNorm epsilon (docs/reference/model.md §2)
LN_EPS = 1e-5
#: depth-wise kernel of the 2-D (3x3) and 3-D (1x3x3) convs (Eq. 10-11)
DW_KERNEL = 3
#: what a GCPA forward shows an observer (``GCPA.observer(name, tensor)``, tensors detached): the prompt-selection
#: weights softmax(Q K^T * tau) (B, k, 1, N) of Eq. 12, the feature F it receives (B, C, H, W) and the prompt path
#: Conv1x1(attn V) (B, C, H, W) that Eq. 12 adds to F (pipeline.models.prompt_diagnostics)
OBSERVED = ("weights", "feature", "path")


def dwconv2d(channels: int) -> nn.Conv2d:
    return nn.Conv2d(channels, channels, DW_KERNEL, padding=DW_KERNEL // 2, groups=channels, bias=False)


def dwconv3d(channels: int) -> nn.Conv3d:
    """Depth-wise 1x3x3 conv over (N, H, W): spatial within each prompt, never across prompts."""
    pad = DW_KERNEL // 2
    return nn.Conv3d(channels, channels, (1, DW_KERNEL, DW_KERNEL), padding=(0, pad, pad), groups=channels, bias=False)


def count(module: nn.Module | None) -> int:
    """Number of parameters of ``module`` (0 for None)."""
    return 0 if module is None else sum(p.numel() for p in module.parameters())


class LayerNorm2d(nn.Module):
    """Restormer's ``WithBias`` LayerNorm over channels at each position of a (B, C, ...) tensor (4-D or 5-D).

    (x - mean_C) / sqrt(var_C + eps) * w + b, variance with ``unbiased=False``, eps 1e-5 (docs/reference/model.md §2).
    """

    def __init__(self, channels: int, eps: float = LN_EPS) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mu = x.mean(1, keepdim=True)
        var = x.var(1, keepdim=True, unbiased=False)
        shape = (1, -1) + (1,) * (x.ndim - 2)
        return (x - mu) / torch.sqrt(var + self.eps) * self.weight.view(shape) + self.bias.view(shape)


class GDFN(nn.Module):
    """Restormer's gated-Dconv feed-forward network, bias-free: 1x1 C->2h, depth-wise 3x3, GELU(x1)*x2, 1x1 h->C."""

    def __init__(self, channels: int, expansion: float) -> None:
        super().__init__()
        hidden = int(channels * expansion)
        self.project_in = nn.Conv2d(channels, 2 * hidden, 1, bias=False)
        self.dwconv = dwconv2d(2 * hidden)
        self.project_out = nn.Conv2d(hidden, channels, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1, x2 = self.dwconv(self.project_in(x)).chunk(2, dim=1)
        return self.project_out(F.gelu(x1) * x2)


class CGPB(nn.Module):
    """Content-gated perception block (Eq. 11): the feature gates a non-linear refinement of the prompts."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.dwconv = dwconv3d(channels)
        self.norm = nn.InstanceNorm3d(channels, affine=False)
        self.project = nn.Conv3d(channels, channels, 1, bias=False)
        self.gate = nn.Conv3d(channels, channels, 1, bias=False)

    def forward(self, prompts: torch.Tensor, feature: torch.Tensor) -> torch.Tensor:
        """prompts (1 or B, C, N, H, W), feature (B, C, H, W) -> P~ (B, C, N, H, W)."""
        refined = self.project(self.norm(self.dwconv(prompts)))
        gate = torch.sigmoid(self.gate(feature.unsqueeze(2)))  # (B, C, 1, H, W), broadcast over N
        return refined * gate + prompts


class GCPA(nn.Module):
    """Gated cross prompting attention (Eq. 10-13): F (B, C, H, W) -> prompt-enhanced F^ (B, C, H, W)."""

    def __init__(self, channels: int, cfg: ModelConfig) -> None:
        super().__init__()
        if channels % cfg.heads:
            raise ValueError(f"GCPA: channels ({channels}) must be divisible by model.heads ({cfg.heads})")
        self.heads = cfg.heads
        self.prompts = nn.Parameter(torch.rand(1, channels, cfg.num_prompts, *cfg.prompt_size))
        self.cgpb = CGPB(channels) if cfg.cgpb else None
        self.norm_feature = LayerNorm2d(channels)
        self.norm_prompt = LayerNorm2d(channels)
        self.to_q = nn.Sequential(nn.Conv2d(channels, channels, 1, bias=False), dwconv2d(channels))
        self.to_kv = nn.Sequential(nn.Conv3d(channels, 2 * channels, 1, bias=False), dwconv3d(2 * channels))
        self.temperature = nn.Parameter(torch.ones(cfg.heads, 1, 1))
        self.project_out = nn.Conv2d(channels, channels, 1, bias=False)
        self.norm_ffn = LayerNorm2d(channels)
        self.ffn = GDFN(channels, cfg.ffn_expansion)
        #: None (the default: nothing is kept) or a callable given each of OBSERVED per forward
        self.observer: Optional[Callable[[str, torch.Tensor], None]] = None

    def _observe(self, name: str, tensor: torch.Tensor) -> None:
        if self.observer is not None:
            self.observer(name, tensor.detach())

    def prompt_parameter(self) -> nn.Parameter:
        """The learnable prompts P, (1, C, N, Hp, Wp)."""
        return self.prompts

    def resized_prompts(self, size: tuple[int, int]) -> torch.Tensor:
        """P bilinearly resized (align_corners=False) to ``size`` = (H, W): (1, C, N, H, W)."""
        p = self.prompts
        if tuple(p.shape[-2:]) == tuple(size):
            return p
        _, c, n, hp, wp = p.shape
        flat = F.interpolate(p.reshape(1, c * n, hp, wp), size=size, mode="bilinear", align_corners=False)
        return flat.reshape(1, c, n, *size)

    def attention(self, feature: torch.Tensor, prompts: torch.Tensor) -> torch.Tensor:
        """Cross prompting attention of Eq. 12 without the projection: (B, C, H, W)."""
        b, c, h, w = feature.shape
        k_heads, n = self.heads, prompts.shape[2]
        q = self.to_q(self.norm_feature(feature)).reshape(b, k_heads, 1, -1)  # (B, k, 1, C_k HW)
        key, value = self.to_kv(self.norm_prompt(prompts)).chunk(2, dim=1)  # (B', C, N, H, W) each

        def tokens(t: torch.Tensor) -> torch.Tensor:  # (B', C, N, H, W) -> (B, k, N, C_k HW)
            t = t.reshape(t.shape[0], k_heads, c // k_heads, n, h * w).transpose(2, 3)
            return t.reshape(t.shape[0], k_heads, n, -1).expand(b, -1, -1, -1)

        key, value = tokens(key), tokens(value)
        q, key = F.normalize(q, dim=-1), F.normalize(key, dim=-1)
        attn = torch.softmax((q @ key.transpose(-2, -1)) * self.temperature, dim=-1)  # (B, k, 1, N)
        self._observe("weights", attn)
        return (attn @ value).reshape(b, c, h, w)

    def forward(self, feature: torch.Tensor) -> torch.Tensor:
        prompts = self.resized_prompts(tuple(feature.shape[-2:]))
        if self.cgpb is not None:
            prompts = self.cgpb(prompts, feature)  # Eq. 11
        path = self.project_out(self.attention(feature, prompts))
        self._observe("feature", feature)
        self._observe("path", path)
        x = path + feature  # Eq. 12
        return x + self.ffn(self.norm_ffn(x))  # Eq. 13 (pre-norm residual)

    def parameter_breakdown(self) -> dict[str, int]:
        """Parameters per part (docs/reference/model.md §5 table)."""
        return {
            "prompts": self.prompts.numel(),
            "cgpb": count(self.cgpb),
            "q": count(self.to_q),
            "kv": count(self.to_kv),
            "out_proj": count(self.project_out),
            "norms": count(self.norm_feature) + count(self.norm_prompt) + count(self.norm_ffn),
            "temperature": self.temperature.numel(),
            "gdfn": count(self.ffn),
        }
