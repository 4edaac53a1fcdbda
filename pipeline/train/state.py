"""Training state on disk: resumable checkpoints and the final model file, written atomically.

Both files hold only tensors and plain Python data, so :func:`pipeline.models.checkpoint.load_checkpoint`
reads them with ``torch.load(weights_only=True)`` (a checkpoint is untrusted input).

- ``<checkpoint dir>/last.pt``: depth/pose nets, optimiser, scheduler, RNG states, the number of
  completed steps, the loss history and the run fingerprint (params + data). A run resumes from it
  only when the fingerprint matches, so a checkpoint of other params never leaks into a run.
- ``<out>/model.pt``: ``{"format", "depth", "pose", "params", "dataset", "size", ...}`` — what
  evaluation, prediction and export load (:func:`pipeline.models.checkpoint.read_model`).
"""

from __future__ import annotations

import io
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.models.checkpoint import CheckpointError, load_checkpoint
from pipeline.utils.atomic import atomic_write_bytes

CHECKPOINT_FILE = "last.pt"


def save_atomic(obj: Any, path: Path) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


def rng_state() -> dict:
    np_state = np.random.get_state(legacy=False)
    return {
        "torch": torch.get_rng_state(),
        "python": random.getstate(),
        "numpy": {"bit_generator": np_state["bit_generator"], "key": np_state["state"]["key"].tolist(),
                  "pos": int(np_state["state"]["pos"])},
    }


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    np.random.set_state({"bit_generator": state["numpy"]["bit_generator"],
                         "state": {"key": np.array(state["numpy"]["key"], dtype=np.uint32),
                                   "pos": state["numpy"]["pos"]}, "has_gauss": 0, "gauss": 0.0})


def read_checkpoint(path: Path, fingerprint: str) -> dict | None:
    """The checkpoint at ``path`` if it belongs to this run (same fingerprint), else None."""
    if not path.is_file():
        return None
    state = load_checkpoint(path)
    if state.get("fingerprint") != fingerprint:
        return None
    for key in ("depth", "optimizer", "scheduler", "step"):
        if key not in state:
            raise CheckpointError(f"{path}: not a PromptMono training checkpoint (no {key!r}); delete it to restart")
    return state
