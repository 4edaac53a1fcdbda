"""The shared pretrained encoder (``promptmono pretrain``): an in-domain stand-in for ImageNet weights.

With ``model.init: pretrained`` every training row of a dataset starts its depth encoder from one encoder,
trained once per dataset by this stage; its decoder (and pose net) start fresh, from ``train.seed``.
The pretraining run is an ordinary training run (:func:`pipeline.train.loop.run_training`) whose params are
derived from a row's by :func:`pretrain_params`:

- the Monodepth2 baseline: ``model.gcpa: false``, every prompt field at its default; ``loss.sd_weight: 0``,
  every other ``sd_*`` field at its default (no self-distillation, so no easy/hard siamese pass);
- day images only: ``train.data: day`` on a pair manifest whose only view is the day image itself
  (:func:`day_pairs`: the rows' day-clear samples, built from the frame manifest alone, so no translation is
  needed or read);
- the rows' pose source and pose net (``pose``), photometric / smoothness / velocity terms, augmentation,
  image size and schedule, the budget times ``pretrain.steps_factor`` (:func:`scaled_profile`);
- ``pretrain.seed`` instead of ``train.seed``, so the seeds of one row share one encoder, as they would share
  ImageNet weights.

Only the fields in :data:`KEPT` (and ``pose``, ``pretrain`` and the train budget) reach the run, so the Table 3
and Table 4 switches (``model.gcpa``, ``model.prompt``, ``model.cgpb``, ``loss.sd_weight``, ``train.data``,
``train.seed``) never change the encoder; dvc.yaml's ``pretrain`` stage lists exactly these params.

Output folder (``models/pretrained/<dataset>``), written atomically:

- ``resnet.pth``: the ResNet weights in torchvision's layout (``conv1.weight``, ``layer1.0.conv1.weight``,
  ..., BatchNorm running statistics, the unused ``fc``), the layout of ``resnet18-f37072fd.pth`` that
  ``model.pretrained`` loads (not Monodepth2's ``encoder.pth``, whose keys carry an ``encoder.`` prefix);
- ``pretrain.json``: ``init``, ``dataset``, the derived params, the frames' fingerprint and the run's summary
  (loss curve, steps). With ``model.init: scratch`` the folder holds only ``{"init": "scratch", "dataset"}``,
  so the stage costs seconds and a row's dependency on it never changes.

Restartable like a row: the run checkpoints into the stage's checkpoint folder and resumes from it.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from pipeline.config import IDENTITY_VIEW, LossConfig, ModelConfig, PairsConfig, PairsDatasetConfig, Params
from pipeline.config.schema import ConfigError
from pipeline.config.train import TrainProfile
from pipeline.utils.atomic import atomic_directory, atomic_write_text

if TYPE_CHECKING:
    import pandas as pd

# torch, pandas and the training loop are imported where they are used: with model.init: scratch the stage
# writes its record in about the time the interpreter takes to start

ENCODER_FILE = "resnet.pth"
RECORD_FILE = "pretrain.json"
#: inside the stage's checkpoint folder: the day-only pair manifest and the training run's own output
DAY_PAIRS_FILE = "day_pairs.parquet"
RUN_DIR = "run"
#: key prefix of the ResNet inside a DepthNet state dict (DepthNet.encoder -> ResnetEncoder.encoder -> ResNet)
RESNET_PREFIX = "encoder.encoder."
#: the row's model / loss fields the pretraining run keeps; every other field takes its default
KEPT = {
    "model": ("encoder_layers", "pretrained", "upsample", "scales", "min_depth", "max_depth", "init_depth_m"),
    "loss": ("photometric_weight", "smoothness_weight", "velocity_weight", "velocity_start_step",
             "velocity_ramp_steps", "ssim_alpha", "automask", "min_reprojection"),
}
#: the row's train fields the pretraining run does not keep (train.data is day, the seed pretrain.seed)
REPLACED_TRAIN = ("seed", "data", "profiles")


class PretrainError(ConfigError):
    """A pretrained encoder folder that is missing, of another dataset, or of other params: names the fix."""


def scaled_profile(profile: TrainProfile, factor: int) -> TrainProfile:
    """``profile`` lasting ``factor`` times as many steps: its epochs and its last-LR epochs times ``factor``
    (the schedule keeps its shape; checkpoint, log and preview intervals stay in steps)."""
    return replace(profile, epochs=profile.epochs * factor, final_epochs=profile.final_epochs * factor)


def _kept(section: Any, default: Any, names: tuple[str, ...]) -> Any:
    return replace(default, **{name: getattr(section, name) for name in names})


def pretrain_params(params: Params) -> Params:
    """The params of the pretraining run of a row with ``params`` (module docstring): Monodepth2 baseline,
    no L_sd, day images, the rows' poses and losses, ``pretrain.steps_factor`` x the budget, ``pretrain.seed``."""
    model = replace(_kept(params.model, ModelConfig(), KEPT["model"]), gcpa=False)
    loss = replace(_kept(params.loss, LossConfig(), KEPT["loss"]), sd_weight=0.0)
    profile = scaled_profile(params.train.selected(), params.pretrain.steps_factor)
    train = replace(params.train, seed=params.pretrain.seed, data="day", profiles={params.train.profile: profile})
    return replace(params, model=model, loss=loss, train=train, pairs=PairsConfig())


def day_pairs(frames: pd.DataFrame, frames_meta: dict, frames_dir: Path, dataset: str,
              seed: int) -> tuple[pd.DataFrame, dict]:
    """The pair manifest of the rows' day-clear samples whose only hard view is the day image itself."""
    from pipeline.data.pairs import build_pairs

    table, meta = build_pairs(frames, frames_dir, frames_dir, PairsDatasetConfig({IDENTITY_VIEW: 1.0}), dataset,
                              seed, frames_meta)
    return table, meta | {"translated_dir": None}


def encoder_state(depth_state: dict) -> dict:
    """The ResNet of a DepthNet state dict, in torchvision's key layout (what ``model.pretrained`` loads)."""
    out = {k[len(RESNET_PREFIX):]: v for k, v in depth_state.items() if k.startswith(RESNET_PREFIX)}
    if not out:
        raise PretrainError(f"no {RESNET_PREFIX}* weights in the depth state dict: not a DepthNet")
    return out


def frames_fingerprint(frames_meta: dict) -> str | None:
    """What identifies an extraction (the same as the training run's fingerprint uses)."""
    return frames_meta.get("root_fingerprint") or frames_meta.get("raw_fingerprint")


def encoder_sections(params: Params) -> Any:
    """The derived params that determine the encoder, as plain JSON data (run-only train keys dropped)."""
    from pipeline.train.loop import run_fingerprint_sections, trained_sections

    return json.loads(json.dumps(run_fingerprint_sections(trained_sections(pretrain_params(params)))))


def _scratch_record(dataset: str) -> dict:
    return {"init": "scratch", "dataset": dataset}


def _write_record_only(out: Path, record: dict) -> None:
    with atomic_directory(out) as tmp:
        atomic_write_text(tmp / RECORD_FILE, json.dumps(record, indent=2, sort_keys=True) + "\n")


def run_pretrain(
    params: Params,
    dataset: str,
    frames_dir: Path,
    out: Path,
    checkpoint_dir: Path,
    device_name: str = "auto",
    progress: Callable[[str], None] = print,
) -> dict:
    """Write ``out`` (module docstring); returns the run's summary ({} on the other ranks of a torchrun job).
    With ``model.init: scratch`` only the record is written: no row starts from an encoder."""
    if params.model.init == "scratch":
        _write_record_only(out, _scratch_record(dataset))
        return _scratch_record(dataset)
    from pipeline.data.manifest import read_frames
    from pipeline.data.pairs import write_pairs
    from pipeline.train.loop import run_training

    derived = pretrain_params(params)
    frames, frames_meta = read_frames(frames_dir / "frames.parquet")
    table, meta = day_pairs(frames, frames_meta, frames_dir, dataset, derived.train.seed)
    write_pairs(checkpoint_dir / DAY_PAIRS_FILE, table, meta)
    summary = run_training(derived, dataset, frames_dir, checkpoint_dir / DAY_PAIRS_FILE, checkpoint_dir / RUN_DIR,
                           checkpoint_dir, device_name, progress)
    if not summary:
        return summary
    record = {"init": "pretrained", "dataset": dataset, "encoder": ENCODER_FILE,
              "encoder_layers": derived.model.encoder_layers, "steps_factor": params.pretrain.steps_factor,
              "frames": frames_fingerprint(frames_meta), "params": encoder_sections(params)}
    _write_encoder_folder(out, checkpoint_dir / RUN_DIR, record)
    return summary | {"init": "pretrained", "encoder": (out / ENCODER_FILE).as_posix()}


def _write_encoder_folder(out: Path, run_dir: Path, record: dict) -> None:
    """``out``: the encoder of the run's model file and the record with the run's summary, together or not at all."""
    from pipeline.models.checkpoint import MODEL_FILE, read_model
    from pipeline.train.loop import SUMMARY_FILE
    from pipeline.train.state import save_atomic

    record = record | {"run": json.loads((run_dir / SUMMARY_FILE).read_text())}
    model = read_model(run_dir / MODEL_FILE)
    with atomic_directory(out) as tmp:
        save_atomic(encoder_state(model["depth"]), tmp / ENCODER_FILE)
        atomic_write_text(tmp / RECORD_FILE, json.dumps(record, indent=2, sort_keys=True) + "\n")


def _differing(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys where two plain-data trees differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [k for key in sorted(set(a) | set(b)) for k in _differing(a.get(key), b.get(key), f"{prefix}{key}.")]
    return [] if a == b else [prefix.rstrip(".")]


def read_record(init_dir: Path) -> dict:
    """The ``pretrain.json`` of a pretrained encoder folder."""
    path = init_dir / RECORD_FILE
    if not path.is_file():
        raise PretrainError(f"{path}: no pretraining record here (run `promptmono pretrain` or "
                            "`dvc repro pretrain@<dataset>` first)")
    return json.loads(path.read_text())


def row_params(params: Params, dataset: str, init_dir: Path | None, frames_dir: Path | None = None) -> Params:
    """A row's params with its encoder's start resolved: unchanged for ``model.init: scratch``; for
    ``pretrained`` ``model.pretrained`` becomes ``init_dir``'s encoder, after checking that it was pretrained on
    this dataset (and these frames) with the params this row derives (:func:`pretrain_params`)."""
    if params.model.init == "scratch":
        return params
    if init_dir is None:
        raise PretrainError("model.init: pretrained needs the pretrained encoder's folder (--init "
                            f"models/pretrained/{dataset}, written by `promptmono pretrain`)")
    record = read_record(init_dir)
    rerun = (f"rerun `promptmono pretrain --dataset {dataset}` (dvc repro pretrain@{dataset}) with this row's "
             "params and model.init=pretrained")
    if record.get("init") != "pretrained":
        raise PretrainError(f"{init_dir}: holds no encoder (written with model.init: {record.get('init')}); {rerun}")
    if record.get("dataset") != dataset:
        raise PretrainError(f"{init_dir}: pretrained on {record.get('dataset')!r}, not {dataset!r}; {rerun}")
    differing = _differing(record.get("params"), encoder_sections(params))
    if differing:
        raise PretrainError(f"{init_dir}: pretrained with other params (differing: {', '.join(differing[:8])}); "
                            f"{rerun}")
    if frames_dir is not None:
        from pipeline.data.manifest import read_frames

        _, frames_meta = read_frames(frames_dir / "frames.parquet")
        if record.get("frames") != frames_fingerprint(frames_meta):
            raise PretrainError(f"{init_dir}: pretrained on another extraction than {frames_dir}; {rerun}")
    model = replace(params.model, pretrained=(init_dir / ENCODER_FILE).as_posix())
    return replace(params, model=model)

