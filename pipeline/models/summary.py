"""Parameter counts of the configured networks (what ``promptmono summary`` prints).

ResNet counts include the unused 1000-way ``fc`` (kept for key compatibility, as docs/reference/model.md's totals do);
``encoder_without_fc`` leaves it out. ``total`` adds the pose network only when it is learned
(``pose.source: learned``); with dataset poses it is not built for training.
"""

from __future__ import annotations

import dataclasses

from pipeline.config.model import ModelConfig, PoseConfig
from pipeline.config.schema import to_dict
from pipeline.models.depth_net import DepthNet
from pipeline.models.gcpa import count
from pipeline.models.pose import PoseNet


def parameter_summary(model_cfg: ModelConfig, pose_cfg: PoseConfig) -> dict:
    """JSON-ready parameter counts of the depth and pose networks (random init: no weight files are read)."""
    model_cfg = dataclasses.replace(model_cfg, pretrained=None)
    pose_cfg = dataclasses.replace(pose_cfg, pretrained=None)
    depth = DepthNet(model_cfg)
    pose = PoseNet(pose_cfg)
    prompt = depth.decoder.prompt
    prompt_n = count(prompt)
    depth_n = count(depth)
    pose_n = count(pose)
    return {
        "encoder": count(depth.encoder),
        "encoder_without_fc": count(depth.encoder) - count(depth.encoder.encoder.fc),
        "decoder": count(depth.decoder) - prompt_n,
        "prompt_module": prompt_n,
        "prompt_breakdown": prompt.parameter_breakdown() if prompt is not None else {},
        "depth_net": depth_n,
        "pose_encoder": count(pose.encoder),
        "pose_decoder": count(pose.decoder),
        "pose": pose_n,
        "total": depth_n + (pose_n if pose_cfg.source == "learned" else 0),
        "config": {"model": to_dict(model_cfg), "pose": to_dict(pose_cfg), "prompt_module": model_cfg.prompt_module},
    }
