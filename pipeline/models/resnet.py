"""ResNet-18 / ResNet-50 with torchvision's attribute names, so ImageNet and Monodepth2 weights load as they are.

Layout (``docs/reference/model.md`` §1.1, from torchvision/models/resnet.py; written from those facts):
``conv1`` (7x7, stride 2, padding 3, no bias) -> ``bn1`` -> ``relu`` -> ``maxpool`` (3, stride 2, padding 1) ->
``layer1..layer4`` -> ``avgpool`` -> ``fc`` (1000 ImageNet classes). ``fc`` is never used by the depth and pose
encoders but is kept so that state-dict keys match (ResNet-18 = 11,689,512 parameters with it).
Blocks: :class:`BasicBlock` (``conv1, bn1, conv2, bn2``) and :class:`Bottleneck` (``conv1..3, bn1..3``, stride
on the 3x3 conv as torchvision's "v1.5"), each with ``downsample.0`` (1x1 conv) / ``downsample.1`` (BN) when the
shape changes. Init as torchvision: ``kaiming_normal_(fan_out, relu)`` for convs, BN weight 1 and bias 0.

:func:`load_imagenet_weights` reads a torchvision ImageNet file (``resnet18-f37072fd.pth``) and, for a
multi-image input (the pose encoder), repeats ``conv1`` over the frames and divides it by their number.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import torch
from torch import nn

from pipeline.models.checkpoint import CheckpointError, load_checkpoint, load_state

#: blocks per stage (He et al. 2016, torchvision resnet18 / resnet50)
STAGE_BLOCKS = {18: (2, 2, 2, 2), 50: (3, 4, 6, 3)}
#: output channels of the four stages before the block expansion
STAGE_WIDTHS = (64, 128, 256, 512)
#: the stem: 7x7 stride-2 conv to 64 channels
STEM_CHANNELS = 64
STEM_KERNEL = 7
#: ImageNet classes of the kept (unused) classifier
IMAGENET_CLASSES = 1000
#: image channels per input frame
RGB = 3


def _conv3x3(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False)


def _conv1x1(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 1, stride=stride, bias=False)


class BasicBlock(nn.Module):
    """Two 3x3 convs with a residual (ResNet-18/34)."""

    expansion = 1

    def __init__(self, cin: int, width: int, stride: int = 1, downsample: Optional[nn.Module] = None) -> None:
        super().__init__()
        self.conv1 = _conv3x3(cin, width, stride)
        self.bn1 = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = _conv3x3(width, width)
        self.bn2 = nn.BatchNorm2d(width)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 (stride here) -> 1x1 x4 with a residual (ResNet-50)."""

    expansion = 4

    def __init__(self, cin: int, width: int, stride: int = 1, downsample: Optional[nn.Module] = None) -> None:
        super().__init__()
        self.conv1 = _conv1x1(cin, width)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = _conv3x3(width, width, stride)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3 = _conv1x1(width, width * self.expansion)
        self.bn3 = nn.BatchNorm2d(width * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


class ResNet(nn.Module):
    """A torchvision-layout ResNet taking ``in_channels`` input channels (3 per stacked frame)."""

    def __init__(self, block: type[BasicBlock] | type[Bottleneck], blocks: tuple[int, ...], in_channels: int = RGB):
        super().__init__()
        self.in_channels = in_channels
        self._cin = STEM_CHANNELS
        self.conv1 = nn.Conv2d(in_channels, STEM_CHANNELS, STEM_KERNEL, stride=2, padding=STEM_KERNEL // 2, bias=False)
        self.bn1 = nn.BatchNorm2d(STEM_CHANNELS)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._stage(block, STAGE_WIDTHS[0], blocks[0], stride=1)
        self.layer2 = self._stage(block, STAGE_WIDTHS[1], blocks[1], stride=2)
        self.layer3 = self._stage(block, STAGE_WIDTHS[2], blocks[2], stride=2)
        self.layer4 = self._stage(block, STAGE_WIDTHS[3], blocks[3], stride=2)
        self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
        self.fc = nn.Linear(STAGE_WIDTHS[3] * block.expansion, IMAGENET_CLASSES)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def _stage(self, block, width: int, n: int, stride: int) -> nn.Sequential:
        cout = width * block.expansion
        downsample = None
        if stride != 1 or self._cin != cout:
            downsample = nn.Sequential(_conv1x1(self._cin, cout, stride), nn.BatchNorm2d(cout))
        layers = [block(self._cin, width, stride, downsample)]
        self._cin = cout
        layers += [block(cout, width) for _ in range(1, n)]
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # ImageNet classification (unused by the encoders)
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.fc(torch.flatten(self.avgpool(x), 1))


def build_resnet(layers: int, in_channels: int = RGB) -> ResNet:
    """ResNet-18 or ResNet-50 (random torchvision init) with ``in_channels`` input channels."""
    if layers not in STAGE_BLOCKS:
        raise ValueError(f"ResNet depth must be one of {sorted(STAGE_BLOCKS)}, got {layers}")
    block = BasicBlock if layers == 18 else Bottleneck
    return ResNet(block, STAGE_BLOCKS[layers], in_channels)


def load_imagenet_weights(resnet: ResNet, path: str | Path, num_input_images: int = 1) -> ResNet:
    """Load a torchvision ImageNet state dict into ``resnet`` (built with ``3 * num_input_images`` inputs).

    For ``num_input_images > 1`` the file's ``conv1.weight`` (64, 3, 7, 7) is concatenated ``num_input_images``
    times along the input channels and divided by ``num_input_images`` (Monodepth2's multi-image encoder,
    docs/reference/model.md §1.1), so a stack of identical frames gives the ImageNet response.
    """
    if resnet.in_channels != RGB * num_input_images:
        raise ValueError(
            f"load_imagenet_weights: the ResNet takes {resnet.in_channels} channels, not {RGB} x {num_input_images}"
        )
    state = dict(load_checkpoint(path))
    conv1 = state.get("conv1.weight")
    if not isinstance(conv1, torch.Tensor) or conv1.ndim != 4 or conv1.shape[1] != RGB:
        raise CheckpointError(
            f"{path}: not a torchvision ImageNet ResNet state dict (no RGB 'conv1.weight'); "
            "use the torchvision file, e.g. resnet18-f37072fd.pth"
        )
    if num_input_images > 1:
        state["conv1.weight"] = torch.cat([conv1] * num_input_images, dim=1) / num_input_images
    load_state(resnet, state, str(path))
    return resnet
