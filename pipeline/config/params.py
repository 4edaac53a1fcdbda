"""The whole of params.yaml: one field per section."""

from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.config.evaluation import EvalConfig
from pipeline.config.extract import ExtractConfig
from pipeline.config.loss import LossConfig
from pipeline.config.model import ModelConfig, PoseConfig
from pipeline.config.pairs import PairsConfig
from pipeline.config.pretrain import PretrainConfig
from pipeline.config.realism import RealismConfig
from pipeline.config.synth import SynthConfig
from pipeline.config.train import TrainConfig
from pipeline.config.translation import TranslationConfig


@dataclass(frozen=True)
class Params:
    """The whole of params.yaml.  Each stage reads only its own section."""

    synth: SynthConfig = field(default_factory=SynthConfig)
    extract: ExtractConfig = field(default_factory=ExtractConfig)
    translation: TranslationConfig = field(default_factory=TranslationConfig)
    pairs: PairsConfig = field(default_factory=PairsConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    pose: PoseConfig = field(default_factory=PoseConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    realism: RealismConfig = field(default_factory=RealismConfig)
