"""Typed, frozen configuration parsed once from ``params.yaml``.

``params.yaml`` is the single source of truth. :func:`load_params` reads it, applies ``--set``
overrides (the ``dvc exp run -S key=value`` syntax) and builds frozen dataclasses; an unknown key or a
value of the wrong type raises :class:`ConfigError` naming the key and what is allowed.

One module per params section (``synth.py``, ``extract.py``, ...), so a DVC stage can depend on the
schema of its own section only. This package imports nothing else of ours.
"""

from pipeline.config.evaluation import EvalConfig
from pipeline.config.extract import CropSetting, ExtractConfig, NuScenesExtractConfig, RobotCarExtractConfig
from pipeline.config.loader import apply_override, load_params
from pipeline.config.loss import LossConfig
from pipeline.config.model import ModelConfig, PoseConfig
from pipeline.config.pairs import IDENTITY_VIEW, PairsConfig, PairsDatasetConfig
from pipeline.config.params import Params
from pipeline.config.realism import RealismConfig
from pipeline.config.schema import ConfigError, build, to_dict
from pipeline.config.synth import (
    DriveConfig,
    NuScenesSynthConfig,
    RobotCarSynthConfig,
    SynthConfig,
    SynthProfile,
    WorldConfig,
)
from pipeline.config.train import AugmentConfig, TrainConfig, TrainProfile
from pipeline.config.translation import (
    SOURCE_CONDITION,
    TARGET_CONDITIONS,
    GanProfile,
    TargetSpec,
    TranslationConfig,
)

__all__ = [
    "EvalConfig",
    "AugmentConfig",
    "LossConfig",
    "ModelConfig",
    "PoseConfig",
    "TrainConfig",
    "TrainProfile",
    "ConfigError",
    "CropSetting",
    "DriveConfig",
    "ExtractConfig",
    "GanProfile",
    "IDENTITY_VIEW",
    "NuScenesExtractConfig",
    "NuScenesSynthConfig",
    "PairsConfig",
    "PairsDatasetConfig",
    "Params",
    "RealismConfig",
    "RobotCarExtractConfig",
    "RobotCarSynthConfig",
    "SOURCE_CONDITION",
    "SynthConfig",
    "SynthProfile",
    "TARGET_CONDITIONS",
    "TargetSpec",
    "TranslationConfig",
    "WorldConfig",
    "apply_override",
    "build",
    "load_params",
    "to_dict",
]
