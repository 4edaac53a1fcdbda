"""Reading network weights safely: one loader for every ``.pth`` this package accepts.

A checkpoint is untrusted input. :func:`load_checkpoint` always uses ``torch.load(weights_only=True)``,
which refuses pickles that would construct arbitrary Python objects (and so run code). Every failure
raises :class:`CheckpointError` naming the file, what went wrong and how to fix it.

:func:`load_state` is a strict ``load_state_dict`` with a readable error (missing / unexpected keys and
shape mismatches). :func:`load_monodepth2_weights` reads a Monodepth2 ``models/weights_<epoch>/`` folder
(``docs/reference/model.md`` §1.7): bare state dicts ``encoder.pth`` (plus the non-tensor entries
``height``, ``width``, ``use_stereo``), ``depth.pth``, ``pose_encoder.pth`` and ``pose.pth``.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

import torch
from torch import nn

#: Monodepth2 checkpoint file names (trainer.save_model; docs/reference/model.md §1.7)
DEPTH_ENCODER_FILE = "encoder.pth"
DEPTH_DECODER_FILE = "depth.pth"
POSE_ENCODER_FILE = "pose_encoder.pth"
POSE_DECODER_FILE = "pose.pth"
#: the PromptMono model file written by training (pipeline.train.state) and read by evaluation/prediction
MODEL_FORMAT = "promptmono-depth/1"
MODEL_FILE = "model.pt"
#: key prefix of the prompt module inside the depth decoder: absent from a Monodepth2 ``depth.pth``
PROMPT_PREFIX = "prompt."
#: how many offending keys an error message lists
MAX_LISTED = 10


class CheckpointError(RuntimeError):
    """A weights file that is missing, unreadable, unsafe, or does not fit the network."""


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _refusal_reason(e: BaseException) -> str:
    """The line of torch's weights-only refusal that names the offending global (its first line is boilerplate)."""
    lines = [line.strip() for line in str(e).splitlines() if line.strip()]
    named = [line for line in lines if "GLOBAL" in line or "Unsupported" in line]
    return (named or lines or [type(e).__name__])[0]


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The dict stored in ``path``, read on the CPU with ``weights_only=True`` (no code in the file runs)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint file here; check the path (or download / train it first)")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(
            f"{path}: this file holds Python objects other than tensors ({_refusal_reason(e)}); a checkpoint is "
            "untrusted input and is refused; re-save it as a plain state_dict (torch.save(net.state_dict(), path))"
        ) from None
    except Exception as e:  # a torn or foreign file surfaces as RuntimeError, OSError, EOFError, KeyError, ...
        raise CheckpointError(
            f"{path}: truncated or not a torch checkpoint ({type(e).__name__}: {_first_line(e)}); "
            "download or save it again"
        ) from None
    if not isinstance(obj, dict):
        raise CheckpointError(
            f"{path}: expected a dict (a state_dict), got {type(obj).__name__}; "
            "save it with torch.save(net.state_dict(), path)"
        )
    return obj


def _listed(keys: list[str]) -> str:
    more = f" ... (+{len(keys) - MAX_LISTED} more)" if len(keys) > MAX_LISTED else ""
    return f"{keys[:MAX_LISTED]}{more}"


def _starts(key: str, prefixes: Iterable[str]) -> bool:
    return any(key.startswith(p) for p in prefixes)


def load_state(
    module: nn.Module,
    state: Mapping[str, Any],
    what: str,
    ignore_missing_prefixes: Iterable[str] = (),
    ignore_unexpected: Iterable[str] = (),
) -> list[str]:
    """Strictly load ``state`` into ``module``; returns the missing keys that were allowed.

    ``ignore_missing_prefixes``: module keys starting with one of these may be absent from ``state`` (they
    keep their current values). ``ignore_unexpected``: ``state`` keys starting with one of these are dropped.
    Anything else that does not match (missing, unexpected, wrong shape, not a tensor) raises
    :class:`CheckpointError` naming ``what`` (e.g. the file path).
    """
    ignore_missing_prefixes, ignore_unexpected = tuple(ignore_missing_prefixes), tuple(ignore_unexpected)
    expected = module.state_dict()
    state = {k: v for k, v in state.items() if not _starts(k, ignore_unexpected)}
    allowed = [k for k in expected if k not in state and _starts(k, ignore_missing_prefixes)]
    missing = [k for k in expected if k not in state and k not in allowed]
    unexpected = [k for k in state if k not in expected]
    wrong = []
    for k, v in expected.items():
        if k not in state:
            continue
        got = state[k]
        if not isinstance(got, torch.Tensor):
            wrong.append(f"{k}: {type(got).__name__}, not a tensor")
        elif tuple(got.shape) != tuple(v.shape):
            wrong.append(f"{k}: {list(got.shape)} (network expects {list(v.shape)})")
    if missing or unexpected or wrong:
        parts = [f"{what}: does not fit {type(module).__name__}"]
        if missing:
            parts.append(f"missing keys {_listed(missing)}")
        if unexpected:
            parts.append(f"unexpected keys {_listed(unexpected)}")
        if wrong:
            parts.append(f"shape mismatches {_listed(wrong)}")
        parts.append("is the network configured like the checkpoint (e.g. model.encoder_layers)?")
        raise CheckpointError("; ".join(parts))
    module.load_state_dict(state, strict=False)  # strictness was checked above; `allowed` keys stay as they are
    return allowed


def load_monodepth2_weights(folder: str | Path, depth_net: nn.Module, pose_net: Optional[nn.Module] = None) -> dict:
    """Load a Monodepth2 weights folder into a :class:`~pipeline.models.depth_net.DepthNet` (and a
    :class:`~pipeline.models.pose.PoseNet` when given).

    ``encoder.pth`` -> ``depth_net.encoder`` (its non-tensor entries, e.g. ``height``/``width``/``use_stereo``,
    are dropped and returned); ``depth.pth`` -> ``depth_net.decoder`` (only ``prompt.*`` may be missing: the
    prompt module is new); ``pose_encoder.pth`` / ``pose.pth`` -> ``pose_net.encoder`` / ``pose_net.decoder``.
    Returns ``{"folder", "loaded": [file names], "prompt_initialised": [keys left at init], "height",
    "width", "use_stereo", "extra_entries"}`` (height/width/use_stereo are None when the file lacks them).
    """
    folder = Path(folder)
    encoder_path = folder / DEPTH_ENCODER_FILE
    encoder_state = load_checkpoint(encoder_path)
    extras = {k: v for k, v in encoder_state.items() if not isinstance(v, torch.Tensor)}
    tensors = {k: v for k, v in encoder_state.items() if isinstance(v, torch.Tensor)}
    load_state(depth_net.encoder, tensors, str(encoder_path))
    decoder_path = folder / DEPTH_DECODER_FILE
    left = load_state(
        depth_net.decoder, load_checkpoint(decoder_path), str(decoder_path), ignore_missing_prefixes=(PROMPT_PREFIX,)
    )
    loaded = [DEPTH_ENCODER_FILE, DEPTH_DECODER_FILE]
    if pose_net is not None:
        for name, part in ((POSE_ENCODER_FILE, pose_net.encoder), (POSE_DECODER_FILE, pose_net.decoder)):
            load_state(part, load_checkpoint(folder / name), str(folder / name))
            loaded.append(name)
    return {
        "folder": str(folder),
        "loaded": loaded,
        "prompt_initialised": left,
        "height": extras.get("height"),
        "width": extras.get("width"),
        "use_stereo": extras.get("use_stereo"),
        "extra_entries": sorted(extras),
    }


def read_model(path: str | Path) -> dict:
    """A PromptMono ``model.pt`` (weights_only); CheckpointError when it is something else."""
    state = load_checkpoint(Path(path))
    if state.get("format") != MODEL_FORMAT:
        raise CheckpointError(
            f"{path}: not a PromptMono model file (format {state.get('format')!r}, expected {MODEL_FORMAT!r}); "
            "for Monodepth2 weights pass the folder with encoder.pth/depth.pth"
        )
    return state
