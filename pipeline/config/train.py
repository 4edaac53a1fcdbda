"""Schema of the ``train`` section: the PromptMono training stage (paper §4.2, Monodepth2 trainer).

``train.profile`` picks one entry of ``train.profiles`` (the budget: resolution, epochs, batch, steps);
``paper`` is the published schedule (20 epochs, batch 16, Adam 1e-4 -> 1e-5 for the last 5 epochs),
``demo`` fits the CPU budget of ``make demo``, ``bench`` trains longer on the synthetic world.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal, Optional, Union

from pipeline.config.schema import (
    ConfigError,
    NonEmpty,
    NonNegativeInt,
    Ordered,
    PositiveInt,
    Probability,
    Range,
    Seed,
    Workers,
)

#: a jitter factor range [low, high] (brightness, contrast, saturation: around 1) and the hue shift range
FactorRange = Annotated[tuple[Annotated[float, Range(0, 10)], Annotated[float, Range(0, 10)]], Ordered()]
HueRange = Annotated[tuple[Annotated[float, Range(-0.5, 0.5)], Annotated[float, Range(-0.5, 0.5)]], Ordered()]
LearningRate = Annotated[float, Range(0, 1, low_open=True)]


@dataclass(frozen=True)
class AugmentConfig:
    """Monodepth2's augmentation (mono_dataset.py): the same draw for every frame of a sample."""

    colour_probability: Probability = 0.5
    brightness: FactorRange = (0.8, 1.2)
    contrast: FactorRange = (0.8, 1.2)
    saturation: FactorRange = (0.8, 1.2)
    hue: HueRange = (-0.1, 0.1)
    flip_probability: Probability = 0.5

    def __post_init__(self) -> None:
        for name in ("colour_probability", "flip_probability"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"train.augment.{name} must be in [0, 1]")


@dataclass(frozen=True)
class TrainProfile:
    """The budget of one training run."""

    size: Annotated[dict[str, tuple[PositiveInt, PositiveInt]], NonEmpty()] = field(
        default_factory=lambda: {"robotcar": (512, 256), "nuscenes": (576, 320)}
    )  # dataset -> network input [width, height] (multiples of 32)
    epochs: PositiveInt = 20
    batch_size: Annotated[int, Range(1, 4096)] = 16
    lr: LearningRate = 1e-4
    # the LR of the last `final_epochs` epochs (paper: "reduced to 1e-5 at the last 5 epochs")
    lr_final: LearningRate = 1e-5
    final_epochs: NonNegativeInt = 5
    steps_per_epoch: Optional[PositiveInt] = None  # null: one pass over the samples (drop_last); else a fixed count
    checkpoint_every: PositiveInt = 500  # steps between checkpoints (and one at the end)
    log_every: PositiveInt = 10  # steps between dvclive loss records
    preview_every: PositiveInt = 200  # steps between depth preview images

    def __post_init__(self) -> None:
        for dataset, (w, h) in self.size.items():
            if w % 32 or h % 32 or w < 32 or h < 32:
                raise ConfigError(f"train profile: size.{dataset} {[w, h]} must be multiples of 32")
        if self.epochs < 1 or self.batch_size < 1 or self.checkpoint_every < 1 or self.log_every < 1:
            raise ConfigError("train profile: epochs, batch_size, checkpoint_every and log_every must be >= 1")
        if not 0 <= self.final_epochs <= self.epochs:
            raise ConfigError(f"train profile: final_epochs {self.final_epochs} must be in [0, epochs]")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise ConfigError("train profile: steps_per_epoch must be >= 1 or null")
        if self.lr <= 0 or self.lr_final <= 0:
            raise ConfigError("train profile: lr and lr_final must be > 0")

    def size_of(self, dataset: str) -> tuple[int, int]:
        if dataset not in self.size:
            raise ConfigError(f"train profile: no size for dataset {dataset!r}; have {sorted(self.size)}")
        return self.size[dataset]

    def lr_at(self, epoch: int) -> float:
        """LR of 0-based ``epoch``: ``lr``, then ``lr_final`` for the last ``final_epochs`` epochs."""
        return self.lr_final if epoch >= self.epochs - self.final_epochs else self.lr


@dataclass(frozen=True)
class TrainConfig:
    seed: Seed = 0
    profile: str = "paper"
    profiles: Annotated[dict[str, TrainProfile], NonEmpty()] = field(default_factory=lambda: {"paper": TrainProfile()})
    data: Literal["translated", "day", "night"] = "translated"  # Table 1 train data: day+translated | day | night
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    resume: bool = True  # continue from the stage's checkpoint when one exists (a killed run)
    workers: Workers = 2  # data-loading processes (0: in the main process); outputs do not depend on it
    amp: bool = True  # CUDA: bf16 autocast + channels_last; ignored on CPU unless cpu_bf16
    cpu_bf16: bool = False
    deterministic: bool = True  # torch.use_deterministic_algorithms (CPU runs are bit-reproducible)
    # CPU intra-op threads: auto (the cores other processes leave free, re-checked during the run:
    # pipeline/train/threads.py) | a count (bit-reproducible across loads) | null (torch's default, one per core)
    threads: Union[Annotated[int, Range(1, 1024)], Literal["auto"], None] = "auto"
    # decoded training images kept in memory per data process (0 = off); results unchanged
    image_cache_mb: Annotated[int, Range(0, 1 << 20)] = 1024

    def __post_init__(self) -> None:
        self.selected()  # params.yaml is valid as a whole, whatever the command

    def selected(self, name: Optional[str] = None) -> TrainProfile:
        name = name or self.profile
        if name not in self.profiles:
            raise ConfigError(f"train.profile: unknown profile {name!r}; defined: {sorted(self.profiles)}")
        return self.profiles[name]
