"""Monodepth2's pose network (``separate_resnet``, ``pairs`` input), ``docs/reference/model.md`` §1.3.

:class:`PoseNet` stacks two frames on the channel axis, encodes them with a 6-channel ResNet (``encoder``,
keys as ``pose_encoder.pth``) and :class:`PoseDecoder` (``decoder``, keys ``net.0..3`` as ``pose.pth``) regresses
an axis-angle rotation and a translation. The caller does Monodepth2's pairing: for a source frame before the
target it passes (source, target) and inverts the transform; for one after it, (target, source).
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from pipeline.config.model import PoseConfig
from pipeline.models.encoder import ResnetEncoder

#: width of the pose decoder's hidden convs (Monodepth2 pose_decoder.py)
POSE_HIDDEN = 256
#: Monodepth2 predicts a motion for 2 frames (num_frames_to_predict_for=2); only index 0 is used by its trainer
FRAMES_PREDICTED = 2
#: axis-angle (3) + translation (3)
POSE_DOF = 6
ROTATION_DOF = 3
#: frames stacked on the encoder's input
FRAMES_IN = 2


#: weight scale of the last pose conv under ``identity_init`` (bias zeroed): outputs ~1e-3 of the default init,
#: i.e. almost no motion, but not exactly zero: the velocity term's gradient (of ||t||) vanishes at t = 0
IDENTITY_INIT_SCALE = 1e-3


class PoseDecoder(nn.Module):
    """Last encoder feature -> (axisangle (B, 3), translation (B, 3)); convs ``net.0..3`` with bias."""

    def __init__(self, num_ch_enc: Sequence[int], output_scale: float, identity_init: bool,
                 translation_scale: float | None = None) -> None:
        super().__init__()
        self.output_scale = output_scale  # rotation (and translation unless translation_scale is given)
        self.translation_scale = output_scale if translation_scale is None else translation_scale
        self.net = nn.ModuleList(
            [
                nn.Conv2d(num_ch_enc[-1], POSE_HIDDEN, 1),  # squeeze
                nn.Conv2d(POSE_HIDDEN, POSE_HIDDEN, 3, padding=1),  # pose0
                nn.Conv2d(POSE_HIDDEN, POSE_HIDDEN, 3, padding=1),  # pose1
                nn.Conv2d(POSE_HIDDEN, POSE_DOF * FRAMES_PREDICTED, 1),  # pose2
            ]
        )
        self.relu = nn.ReLU()
        if identity_init:  # ~identity initial motion
            with torch.no_grad():
                self.net[-1].weight.mul_(IDENTITY_INIT_SCALE)
            nn.init.zeros_(self.net[-1].bias)

    def forward(self, features: Sequence[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        x = features[-1]
        for conv in self.net[:-1]:
            x = self.relu(conv(x))
        x = self.net[-1](x).mean(dim=(2, 3))
        x = x.view(-1, FRAMES_PREDICTED, 1, POSE_DOF)[:, 0, 0]
        return x[:, :ROTATION_DOF] * self.output_scale, x[:, ROTATION_DOF:] * self.translation_scale


class PoseNet(nn.Module):
    """(frame_a, frame_b), each (B, 3, H, W) in [0, 1] -> (axisangle (B, 3), translation (B, 3)) of a -> b."""

    def __init__(self, cfg: PoseConfig) -> None:
        super().__init__()
        self.encoder = ResnetEncoder(cfg.encoder_layers, num_input_images=FRAMES_IN, pretrained=cfg.pretrained)
        self.decoder = PoseDecoder(self.encoder.num_ch_enc, cfg.output_scale, cfg.identity_init, cfg.translation_scale)

    def forward(self, frame_a: torch.Tensor, frame_b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.decoder(self.encoder(torch.cat([frame_a, frame_b], dim=1)))
