"""Diagnostics of the GCPA prompt module: does the prompt selection depend on the image?

GCPA (``pipeline.models.gcpa``) selects among its N learnable prompts with, per head h of k, the weights
``w[h, n] = softmax_n(s_h cos(q_h, key_{h,n}))`` (Eq. 12): ``cos`` is the cosine between the image's
L2-normalised query and each prompt's key, ``s_h`` the learnable scale (``GCPA.temperature``, the paper's
1/tau, initialised to 1). The *prompt path* ``p = Conv1x1(w V)`` (B, C, H, W) is what the prompts add to the
feature ``F`` the module receives (``F~ = p + F``). A prompt module that conditions on the image needs weights
that move away from uniform and differ between images, and a prompt path that varies with them.

Figures (per image and head, then averaged; natural logarithms):

- ``entropy``: ``-sum_n w log w`` of the weights, mean over images and heads; ``entropy_max = log N`` is the
  value of the uniform mix (N = 5: 1.609), 0 a one-hot choice.
- ``top_weight``: the largest of the N weights, mean over images and heads (1/N uniform, 1 one-hot).
- ``logit_range``: ``log max_n w - log min_n w`` = the spread of the scaled logits ``s_h cos`` over the prompts,
  mean over images and heads. Since |cos| <= 1 it is at most ``2 s_h``: with s = 1 the top weight of N = 5
  prompts cannot exceed e^2 / (e^2 + 4) = 0.65, whatever the keys. ``cosine_range`` = logit_range / s_h (mean
  over images and heads): how distinguishable the keys are to the query, at most 2.
- ``scale`` / ``scale_min`` / ``scale_max``: s_h over the heads (mean, min, max).
- ``weights_std``: the standard deviation across the images of each weight w[h, n], mean over (h, n): 0 when
  every image gets the same mix.
- ``path_abs`` / ``feature_abs``: mean |p| and mean |F| over all elements.
- ``path_std`` / ``feature_std``: the standard deviation across the images of each element (c, y, x) of p
  (of F), mean over the elements (population std, over the batch or the test images of one condition).
- ``path_std_to_path_abs`` = path_std / path_abs: how far the prompt path is from a constant bias (0: the same
  map added to every image).
- ``path_std_to_feature_std`` = path_std / feature_std: how much the prompts' contribution varies between
  images against how much the feature it is added to varies.

The std figures need two images or more (absent otherwise). :func:`recording` attaches a
:class:`PromptRecorder` as ``GCPA.observer`` for the duration of a block; outside one the module keeps
nothing, and observing never changes what the module computes.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator, Optional

import numpy as np
import torch
from torch import nn

from pipeline.models.gcpa import GCPA, OBSERVED

#: floor of a weight inside a logarithm: the smallest normal float32, where a float32 softmax weight underflows
#: (it caps logit_range at log(1 / WEIGHT_FLOOR) = 87.3, far beyond any scale GCPA learns)
WEIGHT_FLOOR = float(torch.finfo(torch.float32).tiny)
#: the step-log group of these figures (``prompt/entropy``, ...)
LOG_GROUP = "prompt"


@dataclass(frozen=True)
class PromptForward:
    """One GCPA forward, detached and in float32."""

    weights: torch.Tensor  # (B, k, N) prompt-selection weights, each (image, head) sums to 1
    feature: torch.Tensor  # (B, C, H, W) the feature F the module receives
    path: torch.Tensor  # (B, C, H, W) the prompt path Conv1x1(w V) added to F
    scale: torch.Tensor  # (k,) the learnable scale s (the paper's 1/tau)


class PromptRecorder:
    """The observer of one GCPA module: keeps each forward's tensors until :meth:`take`."""

    def __init__(self, module: GCPA) -> None:
        self.module = module
        self.num_prompts = module.prompts.shape[2]
        self._seen: dict[str, list[torch.Tensor]] = {name: [] for name in OBSERVED}

    def __call__(self, name: str, tensor: torch.Tensor) -> None:
        self._seen[name].append(tensor)

    def take(self) -> list[PromptForward]:
        """The forwards seen since the last call, oldest first (then forgotten)."""
        scale = self.module.temperature.detach().float().reshape(-1)
        out = [PromptForward(w.float()[:, :, 0, :], f.float(), p.float(), scale)
               for w, f, p in zip(*(self._seen[name] for name in OBSERVED))]
        self._seen = {name: [] for name in OBSERVED}
        return out


def gcpa_module(net: nn.Module) -> Optional[GCPA]:
    """The GCPA module inside ``net`` (None for the baseline decoder or PGM+PIM); the decoder has at most one."""
    found = [m for m in net.modules() if isinstance(m, GCPA)]
    if len(found) > 1:
        raise ValueError(f"expected at most one GCPA module, found {len(found)}")
    return found[0] if found else None


@contextmanager
def recording(net: nn.Module, enabled: bool = True) -> Iterator[Optional[PromptRecorder]]:
    """Observe the GCPA module of ``net`` inside the block: yields its recorder, or None when ``enabled`` is
    False or ``net`` has no GCPA. The module's outputs are the same with or without it."""
    module = gcpa_module(net) if enabled else None
    if module is None:
        yield None
        return
    if module.observer is not None:
        raise RuntimeError("the GCPA module is already being recorded")
    recorder = PromptRecorder(module)
    module.observer = recorder
    try:
        yield recorder
    finally:
        module.observer = None


# --------------------------------------------------------------------------------------------------
# Figures (pure functions of the recorded tensors)
# --------------------------------------------------------------------------------------------------


def weight_entropy(weights: torch.Tensor) -> torch.Tensor:
    """``-sum_n w log w`` over the last axis (nats; 0 log 0 = 0): (..., N) -> (...)."""
    return -torch.special.xlogy(weights, weights).sum(-1)


def top_weight(weights: torch.Tensor) -> torch.Tensor:
    """The largest weight over the last axis: (..., N) -> (...)."""
    return weights.max(-1).values


def logit_range(weights: torch.Tensor) -> torch.Tensor:
    """``log max w - log min w`` over the last axis (the spread of the scaled logits): (..., N) -> (...)."""
    logs = weights.clamp_min(WEIGHT_FLOOR).log()
    return logs.max(-1).values - logs.min(-1).values


def across_images_std(x: torch.Tensor) -> Optional[float]:
    """Population std over the first axis (the images) of each element, mean over the elements; None for
    fewer than 2 images."""
    if x.shape[0] < 2:
        return None
    return float(x.double().std(0, unbiased=False).mean())


def mean_abs(x: torch.Tensor) -> float:
    return float(x.double().abs().mean())


def ratio(numerator: Optional[float], denominator: Optional[float]) -> Optional[float]:
    """``numerator / denominator``; None when either is missing or the denominator is 0."""
    if numerator is None or not denominator:
        return None
    return numerator / denominator


def total_variation(a: np.ndarray, b: np.ndarray) -> float:
    """Total-variation distance between two mixes, ``1/2 sum_n |a_n - b_n|`` per row (head), mean over rows:
    0 for the same mix, 1 for mixes with no prompt in common. ``a``, ``b``: (k, N) or (N,)."""
    a, b = np.atleast_2d(np.asarray(a, dtype=np.float64)), np.atleast_2d(np.asarray(b, dtype=np.float64))
    if a.shape != b.shape:
        raise ValueError(f"mixes of different shapes {a.shape} and {b.shape}")
    return float(0.5 * np.abs(a - b).sum(-1).mean())


def selection_figures(weights: torch.Tensor, scale: torch.Tensor) -> dict[str, float]:
    """entropy, entropy_max, top_weight, logit_range, cosine_range, scale (mean/min/max) and, for two images
    or more, weights_std of weights (B, k, N) and the scale s (k,) (module docstring)."""
    spread = logit_range(weights)
    out = {
        "entropy": float(weight_entropy(weights).mean()),
        "entropy_max": float(np.log(weights.shape[-1])),
        "top_weight": float(top_weight(weights).mean()),
        "logit_range": float(spread.mean()),
        "cosine_range": float((spread / scale.reshape(1, -1)).mean()),
        "scale": float(scale.mean()),
        "scale_min": float(scale.min()),
        "scale_max": float(scale.max()),
    }
    std = across_images_std(weights)
    return out if std is None else out | {"weights_std": std}


def path_figures(path_abs: float, path_std: Optional[float], feature_abs: float,
                 feature_std: Optional[float]) -> dict[str, float]:
    """The prompt path's magnitude and variation against the feature's (module docstring); the ratios and the
    stds only where they exist."""
    out = {"path_abs": path_abs, "path_std": path_std, "feature_abs": feature_abs, "feature_std": feature_std,
           "path_std_to_path_abs": ratio(path_std, path_abs),
           "path_std_to_feature_std": ratio(path_std, feature_std)}
    return {k: v for k, v in out.items() if v is not None}


def batch_figures(forward: PromptForward) -> dict[str, float]:
    """Every figure of one forward, the images being its batch."""
    return selection_figures(forward.weights, forward.scale) | path_figures(
        mean_abs(forward.path), across_images_std(forward.path), mean_abs(forward.feature),
        across_images_std(forward.feature))


def step_logs(recorder: Optional[PromptRecorder]) -> dict[str, float]:
    """``{"prompt/<figure>": value}`` of the last forward the recorder saw ({} without a recorder or forward)."""
    forwards = recorder.take() if recorder is not None else []
    if not forwards:
        return {}
    return {f"{LOG_GROUP}/{k}": v for k, v in batch_figures(forwards[-1]).items()}


# --------------------------------------------------------------------------------------------------
# Over many forwards (the test images of one condition)
# --------------------------------------------------------------------------------------------------


class ElementMoments:
    """Running sums over images of each element of a (B, ...) map: mean |x| and the across-images std."""

    def __init__(self) -> None:
        self.images = 0
        self.total: Optional[torch.Tensor] = None
        self.squares: Optional[torch.Tensor] = None
        self.abs_total = 0.0

    def add(self, x: torch.Tensor) -> None:
        x = x.detach().double().cpu()
        if self.total is None:
            self.total, self.squares = torch.zeros(x.shape[1:], dtype=torch.float64), \
                torch.zeros(x.shape[1:], dtype=torch.float64)
        self.images += x.shape[0]
        self.total += x.sum(0)
        self.squares += (x * x).sum(0)
        self.abs_total += float(x.abs().sum())

    def mean_abs(self) -> Optional[float]:
        if not self.images:
            return None
        return self.abs_total / (self.images * self.total.numel())

    def std(self) -> Optional[float]:
        """The population std across the images of each element, mean over the elements (None below 2)."""
        if self.images < 2:
            return None
        mean = self.total / self.images
        return float((self.squares / self.images - mean * mean).clamp_min(0.0).sqrt().mean())
