"""The Monodepth2 ResNet encoder (depth: one image; pose: two stacked frames), ``docs/reference/model.md`` §1.1.

The ResNet sits under ``encoder`` so state-dict keys read ``encoder.conv1.weight`` etc., as in a Monodepth2
``encoder.pth`` / ``pose_encoder.pth``. The forward pass returns five features, f0 at 1/2 of the input (after
conv1/bn1/relu) and f1..f4 at 1/4..1/32 (layer1 after the max-pool, layer2..layer4).
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from pipeline.models.resnet import RGB, STAGE_WIDTHS, STEM_CHANNELS, build_resnet, load_imagenet_weights

#: input normalisation (x - 0.45) / 0.225, one scalar for every channel (Monodepth2 networks/resnet_encoder.py)
INPUT_MEAN = 0.45
INPUT_STD = 0.225
#: channel multiplier of the bottleneck stages (ResNet-50)
BOTTLENECK_EXPANSION = 4


def encoder_channels(layers: int) -> list[int]:
    """``num_ch_enc``: [64, 64, 128, 256, 512] for ResNet-18, entries 1..4 x4 for ResNet-50."""
    mult = 1 if layers == 18 else BOTTLENECK_EXPANSION
    return [STEM_CHANNELS] + [w * mult for w in STAGE_WIDTHS]


class ResnetEncoder(nn.Module):
    """ResNet feature pyramid of ``num_input_images`` RGB frames in [0, 1] stacked on the channel axis."""

    def __init__(self, layers: int, num_input_images: int = 1, pretrained: Optional[str] = None) -> None:
        super().__init__()
        if num_input_images < 1:
            raise ValueError(f"ResnetEncoder: num_input_images must be >= 1, got {num_input_images}")
        self.encoder = build_resnet(layers, RGB * num_input_images)
        if pretrained is not None:
            load_imagenet_weights(self.encoder, pretrained, num_input_images)
        # avgpool/fc are never used; fc stays in the state_dict (checkpoint compatibility) but is frozen, so
        # optimisers and DistributedDataParallel see no parameter without a gradient
        self.encoder.fc.requires_grad_(False)
        self.num_ch_enc = encoder_channels(layers)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:  # (B, 3n, H, W) -> 5 maps at 1/2 .. 1/32
        net = self.encoder
        x = (x - INPUT_MEAN) / INPUT_STD
        f0 = net.relu(net.bn1(net.conv1(x)))
        f1 = net.layer1(net.maxpool(f0))
        f2 = net.layer2(f1)
        f3 = net.layer3(f2)
        f4 = net.layer4(f3)
        return [f0, f1, f2, f3, f4]
