"""The depth network (paper Eq. 5-6): ResNet encoder + prompting-based depth decoder.

``encoder`` and ``decoder`` carry Monodepth2's key names (``encoder.pth`` / ``depth.pth``), so
:func:`pipeline.models.checkpoint.load_monodepth2_weights` can start from a Monodepth2 model.
"""

from __future__ import annotations

import torch
from torch import nn

from pipeline.config.model import ModelConfig
from pipeline.models.depth_decoder import DepthDecoder
from pipeline.models.encoder import ResnetEncoder

#: the encoder downsamples 5 times, so H and W must be multiples of 2^5 (Monodepth2 options.py)
SIZE_MULTIPLE = 32


class DepthNet(nn.Module):
    """Image (B, 3, H, W) in [0, 1], H and W multiples of 32 -> ``{scale: disparity (B, 1, H/2^s, W/2^s)}``."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.encoder = ResnetEncoder(cfg.encoder_layers, pretrained=cfg.pretrained)
        self.decoder = DepthDecoder(self.encoder.num_ch_enc, cfg)

    def forward(self, image: torch.Tensor) -> dict[int, torch.Tensor]:
        h, w = image.shape[-2:]
        if h % SIZE_MULTIPLE or w % SIZE_MULTIPLE:
            raise ValueError(f"DepthNet: input {h}x{w}: height and width must be multiples of {SIZE_MULTIPLE}")
        return self.decoder(self.encoder(image))


def to_channels_last(net: nn.Module) -> nn.Module:
    """Put every 2-D convolution's weight in channels_last (CUDA bf16 training), in place.

    ``net.to(memory_format=torch.channels_last)`` would fail on the GCPA module: its Conv3d weights are 5-D,
    and torch applies the 4-D format to every 4-D or 5-D tensor. Returns ``net``."""
    for module in net.modules():
        if isinstance(module, nn.Conv2d):
            module.to(memory_format=torch.channels_last)
    return net
