"""CycleGAN networks with the original implementation's module layout, so checkpoints interchange.

Architecture facts (``docs/reference/model.md`` §4, read from junyanz/pytorch-CycleGAN-and-pix2pix
``models/networks.py``; written here from those facts, not copied):

* :class:`ResnetGenerator`: ``model`` is one ``nn.Sequential``: ReflectionPad(3), Conv7x7 (bias),
  InstanceNorm, ReLU; two stride-2 Conv3x3 (zero padding 1) + IN + ReLU; ``n_blocks`` :class:`ResnetBlock`;
  two ConvTranspose3x3 (stride 2, padding 1, output_padding 1) + IN + ReLU; ReflectionPad(3), Conv7x7
  (bias), Tanh. With ngf 64 / 9 blocks the state dict has 48 tensors (``model.1``, ``model.4``,
  ``model.7``, ``model.{10..18}.conv_block.{1,5}``, ``model.19``, ``model.22``, ``model.26``) and
  **11,378,179** parameters (6 blocks: 7,837,699).
* :class:`NLayerDiscriminator`: the 70x70 PatchGAN (ndf 64, n_layers 3): Conv4x4 s2 + LeakyReLU(0.2);
  ``n_layers - 1`` Conv4x4 s2 + IN + LReLU; one Conv4x4 s1 + IN + LReLU; Conv4x4 s1 to one channel, no
  sigmoid (LSGAN). Keys ``model.{0,2,5,8,11}``, **2,764,737** parameters.
* Instance norm is ``InstanceNorm2d(affine=False, track_running_stats=False)``: no parameters and no
  buffers, and every conv before it has a bias (``use_bias = True`` for instance norm).
* Init ``normal`` with gain 0.02: conv weights ~ N(0, 0.02), biases 0.

:func:`load_generator` reads any generator checkpoint in that layout (ours or an official
``latest_net_G_A.pth`` / ``latest_net_G.pth``) with ``torch.load(weights_only=True)``, strips the
InstanceNorm running statistics that 2018-era checkpoints carry, infers ``ngf`` and ``n_blocks`` from
the shapes and loads strictly.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

import torch
from torch import nn

from pipeline.models.checkpoint import CheckpointError, load_checkpoint, load_state

#: downsampling stages of the ResNet generator (fixed in the original: 2, so sizes must divide by 4)
N_DOWNSAMPLING = 2
SIZE_MULTIPLE = 2**N_DOWNSAMPLING
#: LeakyReLU slope and conv kernel of the PatchGAN (docs/reference/model.md §4)
LEAKY_SLOPE = 0.2
D_KERNEL = 4
#: ``init_type normal`` with ``init_gain 0.02`` (docs/reference/model.md §4)
INIT_GAIN = 0.02
#: buffer names that old (track_running_stats=True) checkpoints carry for InstanceNorm layers
STALE_NORM_BUFFERS = ("running_mean", "running_var", "num_batches_tracked")


def _norm(channels: int) -> nn.InstanceNorm2d:
    return nn.InstanceNorm2d(channels, affine=False, track_running_stats=False)


class ResnetBlock(nn.Module):
    """``x + conv_block(x)``; ``conv_block`` = ReflPad1, Conv3x3, IN, ReLU, ReflPad1, Conv3x3, IN (convs at 1 and 5)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv_block = nn.Sequential(
            nn.ReflectionPad2d(1),
            nn.Conv2d(channels, channels, 3, bias=True),
            _norm(channels),
            nn.ReLU(True),
            nn.ReflectionPad2d(1),
            nn.Conv2d(channels, channels, 3, bias=True),
            _norm(channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv_block(x)  # no ReLU after the sum (docs/reference/model.md §4)


class ResnetGenerator(nn.Module):
    """The CycleGAN ResNet generator (``resnet_9blocks`` / ``resnet_6blocks``), RGB in [-1, 1] -> RGB in [-1, 1].

    Input height and width must be multiples of 4 (two stride-2 stages); the output has the input's size.
    """

    def __init__(self, ngf: int = 64, n_blocks: int = 9, input_nc: int = 3, output_nc: int = 3) -> None:
        super().__init__()
        if ngf < 1 or n_blocks < 0:
            raise ValueError(f"ResnetGenerator: ngf must be >= 1 and n_blocks >= 0, got {ngf}, {n_blocks}")
        self.ngf, self.n_blocks = ngf, n_blocks
        layers: list[nn.Module] = [
            nn.ReflectionPad2d(3),
            nn.Conv2d(input_nc, ngf, 7, bias=True),
            _norm(ngf),
            nn.ReLU(True),
        ]
        for i in range(N_DOWNSAMPLING):
            c = ngf * 2**i
            layers += [nn.Conv2d(c, 2 * c, 3, stride=2, padding=1, bias=True), _norm(2 * c), nn.ReLU(True)]
        c = ngf * 2**N_DOWNSAMPLING
        layers += [ResnetBlock(c) for _ in range(n_blocks)]
        for i in range(N_DOWNSAMPLING):
            c = ngf * 2 ** (N_DOWNSAMPLING - i)
            layers += [
                nn.ConvTranspose2d(c, c // 2, 3, stride=2, padding=1, output_padding=1, bias=True),
                _norm(c // 2),
                nn.ReLU(True),
            ]
        layers += [nn.ReflectionPad2d(3), nn.Conv2d(ngf, output_nc, 7, bias=True), nn.Tanh()]
        self.model = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, 3, H, W) -> (B, 3, H, W)
        return self.model(x)


class NLayerDiscriminator(nn.Module):
    """The PatchGAN discriminator (``basic`` = 70x70 receptive field with n_layers 3); raw scores, no sigmoid."""

    def __init__(self, ndf: int = 64, n_layers: int = 3, input_nc: int = 3) -> None:
        super().__init__()
        if ndf < 1 or n_layers < 1:
            raise ValueError(f"NLayerDiscriminator: ndf and n_layers must be >= 1, got {ndf}, {n_layers}")
        layers: list[nn.Module] = [
            nn.Conv2d(input_nc, ndf, D_KERNEL, stride=2, padding=1),
            nn.LeakyReLU(LEAKY_SLOPE, True),
        ]
        mult = 1
        for n in range(1, n_layers + 1):
            prev, mult = mult, min(2**n, 8)
            stride = 2 if n < n_layers else 1  # the last of these keeps the resolution (docs/reference/model.md §4)
            layers += [
                nn.Conv2d(ndf * prev, ndf * mult, D_KERNEL, stride=stride, padding=1, bias=True),
                _norm(ndf * mult),
                nn.LeakyReLU(LEAKY_SLOPE, True),
            ]
        layers += [nn.Conv2d(ndf * mult, 1, D_KERNEL, stride=1, padding=1)]
        self.model = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, 3, H, W) -> (B, 1, h, w) patch scores
        return self.model(x)


def init_weights(net: nn.Module, gain: float = INIT_GAIN) -> nn.Module:
    """``init_type normal``: conv/linear weights ~ N(0, gain), biases 0 (docs/reference/model.md §4)."""
    for m in net.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
            nn.init.normal_(m.weight, 0.0, gain)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    return net


def count_parameters(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())


# --------------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------------

_BLOCK_KEY = re.compile(r"^model\.(\d+)\.conv_block\.1\.weight$")


def clean_state_dict(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Drop ``module.`` prefixes (DataParallel) and InstanceNorm running stats / ``num_batches_tracked``
    (old checkpoints; our norm layers have no buffers), as the original ``load_networks`` does."""
    out = {}
    for key, value in state.items():
        key = key.removeprefix("module.")
        if key.rsplit(".", 1)[-1] in STALE_NORM_BUFFERS:
            continue
        out[key] = value
    return out


def infer_generator_shape(state: Mapping[str, torch.Tensor]) -> tuple[int, int]:
    """``(ngf, n_blocks)`` of a ResNet-generator state dict (from ``model.1.weight`` and the block keys)."""
    first = state.get("model.1.weight")
    if first is None or first.ndim != 4:
        raise CheckpointError(
            "not a CycleGAN ResNet generator state dict: no 4-D 'model.1.weight' "
            f"(first keys: {sorted(state)[:5]})"
        )
    blocks = sorted(int(m.group(1)) for k in state if (m := _BLOCK_KEY.match(k)))
    return int(first.shape[0]), len(blocks)


def read_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """A bare ``{name: tensor}`` state dict from ``path``, read with ``weights_only=True`` (no code runs)."""
    obj = load_checkpoint(path)
    if "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    if not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(f"{path}: expected a dict of tensors (a state_dict), got other values too")
    return dict(obj)


def load_generator_state(state: Mapping[str, torch.Tensor], where: str = "checkpoint") -> ResnetGenerator:
    """Build a :class:`ResnetGenerator` matching ``state`` and load it strictly (after cleaning)."""
    state = clean_state_dict(state)
    ngf, n_blocks = infer_generator_shape(state)
    net = ResnetGenerator(ngf=ngf, n_blocks=n_blocks)
    load_state(net, state, f"{where} (a CycleGAN ResnetGenerator with ngf={ngf}, n_blocks={n_blocks})")
    return net.eval()


def load_generator(path: str | Path) -> ResnetGenerator:
    """Load a generator checkpoint (ours or an official ``latest_net_G_A.pth``) for inference."""
    return load_generator_state(read_state_dict(path), str(path))
