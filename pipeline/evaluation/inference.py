"""Loading a depth model for evaluation and turning its output into depth at the GT resolution.

Models: a PromptMono ``model.pt`` (``pipeline.models.checkpoint.read_model``: the DepthNet state dict and the
params it was trained with) or an official Monodepth2 weights folder (``encoder.pth`` + ``depth.pth``,
``docs/reference/model.md`` §1.7; network size from the ``height``/``width`` entries of encoder.pth,
disparity range Monodepth2's default 0.1-100 m).

Prediction (Monodepth2 ``evaluate_depth.py``, docs/reference/model.md §1.6; ADDS the same): the extracted test image is
resized with cv2 INTER_AREA to the network size when they differ (the extractor's own resampling), the
sigmoid output of scale 0 goes through ``disp_to_depth(min_depth, max_depth)``, and the *scaled
disparity* is brought to the GT resolution as the protocol says (:func:`to_gt_resolution`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import torch

from pipeline.config import ModelConfig, build
from pipeline.data.images import load_rgb
from pipeline.geometry.warp import disp_to_depth
from pipeline.models.checkpoint import (
    DEPTH_DECODER_FILE,
    DEPTH_ENCODER_FILE,
    MODEL_FILE,
    CheckpointError,
    load_checkpoint,
    load_monodepth2_weights,
    load_state,
    read_model,
)
from pipeline.models.depth_net import DepthNet

#: a key only ResNet-50 (bottleneck blocks) has in a Monodepth2 encoder.pth (docs/reference/model.md §1.7)
RESNET50_MARKER_KEY = "encoder.layer1.0.conv3.weight"


def _train_section(params: dict, section: str) -> dict:
    value = params.get(section)
    return value if isinstance(value, dict) else {}


def _promptmono_model(path: Path) -> tuple[DepthNet, dict]:
    state = read_model(path)
    params = state.get("params") or {}
    if "model" not in params or "depth" not in state:
        raise CheckpointError(f"{path}: a model file without params.model or depth weights; re-run training")
    cfg = build(ModelConfig, dict(params["model"]), "model")
    # the weights come from the file: no ImageNet / Monodepth2 initialisation (their files may be absent here)
    cfg = dataclasses.replace(cfg, pretrained=None, monodepth2_weights=None)
    net = DepthNet(cfg)
    load_state(net, state["depth"], f"{path} (depth)")
    train, loss = _train_section(params, "train"), _train_section(params, "loss")
    size = state.get("size")
    if not size or len(size) != 2:
        raise CheckpointError(f"{path}: expected the network input size [W, H] in the model file, got {size!r}")
    meta = {
        "kind": "promptmono", "path": str(path), "dataset": state.get("dataset"), "size": [int(v) for v in size],
        "min_depth": cfg.min_depth, "max_depth": cfg.max_depth, "encoder_layers": cfg.encoder_layers,
        "backbone": f"ResNet{cfg.encoder_layers}", "prompt_module": cfg.prompt_module,
        "steps": state.get("steps"), "pose_source": _train_section(params, "pose").get("source"),
        "train_data": train.get("data"), "profile": train.get("profile"),
        "velocity_weight": loss.get("velocity_weight"),
    }
    return net, meta


def _monodepth2_model(folder: Path) -> tuple[DepthNet, dict]:
    for name in (DEPTH_ENCODER_FILE, DEPTH_DECODER_FILE):
        if not (folder / name).is_file():
            raise CheckpointError(f"{folder}: expected a Monodepth2 weights folder with {DEPTH_ENCODER_FILE} and "
                                  f"{DEPTH_DECODER_FILE}, got no {name}")
    layers = 50 if RESNET50_MARKER_KEY in load_checkpoint(folder / DEPTH_ENCODER_FILE) else 18
    cfg = ModelConfig(encoder_layers=layers, gcpa=False)
    net = DepthNet(cfg)
    info = load_monodepth2_weights(folder, net)
    if info["height"] is None or info["width"] is None:
        raise CheckpointError(f"{folder / DEPTH_ENCODER_FILE}: no height/width entries (Monodepth2 saves the "
                              "training size there); cannot tell the network input size")
    meta = {
        "kind": "monodepth2", "path": str(folder), "dataset": None, "size": [int(info["width"]), int(info["height"])],
        "min_depth": cfg.min_depth, "max_depth": cfg.max_depth, "encoder_layers": layers,
        "backbone": f"ResNet{layers}", "prompt_module": None, "steps": None, "pose_source": None,
        "train_data": None, "profile": None, "velocity_weight": None, "use_stereo": info["use_stereo"],
    }
    return net, meta


def load_depth_model(path: str | Path) -> tuple[DepthNet, dict]:
    """``(DepthNet in eval mode, meta)`` of a PromptMono ``model.pt`` (or the folder of `promptmono train` that
    holds it) or a Monodepth2 weights folder.

    ``meta``: kind, path, dataset, size [W, H], min_depth, max_depth, encoder_layers, backbone, prompt_module,
    steps, pose_source, train_data, profile, velocity_weight. CheckpointError / ConfigError when unusable.
    """
    path = Path(path)
    if path.is_dir() and (path / MODEL_FILE).is_file() and not (path / DEPTH_ENCODER_FILE).is_file():
        path = path / MODEL_FILE
    net, meta = _monodepth2_model(path) if path.is_dir() else _promptmono_model(path)
    return net.eval(), meta


def load_image(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """RGB float32 ``(3, H, W)`` in [0, 1] of an extracted image, INTER_AREA-resized to ``size`` = (W, H)."""
    return np.ascontiguousarray(load_rgb(path, size).transpose(2, 0, 1))


def predict_disparity(net: torch.nn.Module, images: torch.Tensor, min_depth: float, max_depth: float) -> np.ndarray:
    """Scaled disparity ``(B, H, W)`` float32 (``disp_to_depth`` of scale 0), eval mode, no gradients."""
    device = next(net.parameters()).device
    net.eval()
    with torch.no_grad():
        disp = net(images.to(device=device, dtype=torch.float32))[0]
        scaled, _ = disp_to_depth(disp, min_depth, max_depth)
    return scaled[:, 0].float().cpu().numpy()


def predict_depth(net: torch.nn.Module, images: torch.Tensor, min_depth: float, max_depth: float) -> np.ndarray:
    """Depth ``(B, H, W)`` float32 at the network resolution (``1 / scaled disparity``)."""
    return 1.0 / predict_disparity(net, images, min_depth, max_depth)


def to_gt_resolution(disparity: np.ndarray, size: tuple[int, int], resize: str) -> np.ndarray:
    """Depth ``(h, w)`` from a scaled disparity ``(H, W)``, resized to ``size`` = (w, h) as the protocol says.

    ``disparity_bilinear``: cv2 bilinear on the disparity, then 1 / disparity (Monodepth2, ADDS);
    ``nearest``: cv2 nearest (RNW/STEPS; nearest commutes with the inversion);
    ``depth_bilinear_aligned``: depth bilinearly upsampled with ``align_corners=True`` (md4all, torch).
    """
    w, h = size
    disparity = np.asarray(disparity, dtype=np.float32)
    if resize == "disparity_bilinear":
        return 1.0 / cv2.resize(disparity, (w, h), interpolation=cv2.INTER_LINEAR)
    if resize == "nearest":
        return 1.0 / cv2.resize(disparity, (w, h), interpolation=cv2.INTER_NEAREST)
    if resize == "depth_bilinear_aligned":
        depth = torch.from_numpy(1.0 / disparity)[None, None]
        up = torch.nn.functional.interpolate(depth, size=(h, w), mode="bilinear", align_corners=True)
        return up[0, 0].numpy()
    raise ValueError(f"unknown resize mode {resize!r}")
