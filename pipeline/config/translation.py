"""Schema of the ``translation`` section (CycleGAN day -> night / day -> rain, paper §3.2.1 Eq. 4).

Every default of :class:`GanProfile` is the original CycleGAN's (``docs/reference/model.md`` §4:
junyanz/pytorch-CycleGAN-and-pix2pix ``options/{base,train}_options.py``, ``models/networks.py``,
``models/cycle_gan_model.py``), so ``profiles: {faithful: {}}`` is the published configuration. The
embedded demo selects a shrunk profile (``translation.profile``) to fit its CPU budget.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal, Optional

from pipeline.config.schema import (
    ConfigError,
    FilePath,
    NonEmpty,
    NonNegative,
    NonNegativeInt,
    PositiveInt,
    Range,
    Seed,
)

#: the condition every GAN translates from (manifest ``condition`` vocabulary)
SOURCE_CONDITION = "day-clear"
#: GAN target name -> the manifest condition whose real images are its domain B
TARGET_CONDITIONS: dict[str, str] = {"night": "night", "rain": "day-rain"}
DATASETS = ("robotcar", "nuscenes")


@dataclass(frozen=True)
class GanProfile:
    """One CycleGAN configuration: networks, losses, optimiser, schedule and data preprocessing."""

    # ResnetGenerator (netG resnet_9blocks)
    ngf: Annotated[int, Range(1, 1024)] = 64
    n_blocks: Annotated[int, Range(0, 64)] = 9
    norm: Literal["instance"] = "instance"  # the only norm official CycleGAN checkpoints use
    padding: Literal["reflect"] = "reflect"
    # NLayerDiscriminator (netD basic = 70x70 PatchGAN)
    ndf: Annotated[int, Range(1, 1024)] = 64
    n_layers_d: Annotated[int, Range(1, 8)] = 3
    init_gain: Annotated[float, Range(0, 1, low_open=True)] = 0.02  # init_type normal
    # losses (cycle_gan_model.py)
    gan_mode: Literal["lsgan", "vanilla"] = "lsgan"
    lambda_cycle: NonNegative = 10.0  # lambda_A = lambda_B
    lambda_identity: NonNegative = 0.5  # times lambda_cycle: an effective identity weight of 5
    pool_size: NonNegativeInt = 50
    # optimiser and LR policy "linear"
    lr: Annotated[float, Range(0, 1, low_open=True)] = 2e-4
    beta1: Annotated[float, Range(0, 1, high_open=True)] = 0.5
    beta2: Annotated[float, Range(0, 1, high_open=True)] = 0.999
    n_epochs: PositiveInt = 100  # epochs at the initial LR
    n_epochs_decay: NonNegativeInt = 100  # epochs of linear decay towards 0
    iterations_per_epoch: Optional[PositiveInt] = None  # None: the original's max(|A|, |B|) / batch_size
    batch_size: Annotated[int, Range(1, 256)] = 1
    # data (base_dataset.py get_transform)
    preprocess: Literal["resize_and_crop", "scale_width_and_crop", "crop"] = "resize_and_crop"
    load_size: Annotated[int, Range(4, 8192)] = 286
    crop_size: Annotated[int, Range(4, 8192)] = 256
    flip: bool = True
    # logging
    sample_images: Annotated[int, Range(0, 64)] = 2  # held-out day images in the sample grid (dvclive)
    sample_every: PositiveInt = 1  # epochs between sample grids (the last epoch always gets one)

    def __post_init__(self) -> None:
        if self.crop_size % 4:
            raise ConfigError(f"translation profile: crop_size {self.crop_size} must be a multiple of 4")
        if self.preprocess != "crop" and self.load_size < self.crop_size:
            raise ConfigError(f"translation profile: load_size {self.load_size} < crop_size {self.crop_size}")
        for name in ("ngf", "ndf", "n_layers_d", "n_epochs", "batch_size", "crop_size", "sample_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"translation profile: {name} must be >= 1, got {getattr(self, name)}")
        if self.n_epochs_decay < 0 or self.n_blocks < 0 or self.pool_size < 0:
            raise ConfigError("translation profile: n_epochs_decay, n_blocks and pool_size must be >= 0")
        if self.iterations_per_epoch is not None and self.iterations_per_epoch < 1:
            raise ConfigError("translation profile: iterations_per_epoch must be >= 1 or null")

    @property
    def total_epochs(self) -> int:
        return self.n_epochs + self.n_epochs_decay


@dataclass(frozen=True)
class TargetSpec:
    """One GAN to train: ``dataset``'s day-clear images -> ``target``'s images."""

    dataset: Literal["robotcar", "nuscenes"]
    target: Literal["night", "rain"]


def _default_targets() -> dict[str, TargetSpec]:
    return {
        "robotcar-night": TargetSpec("robotcar", "night"),
        "nuscenes-night": TargetSpec("nuscenes", "night"),
        "nuscenes-rain": TargetSpec("nuscenes", "rain"),
    }


@dataclass(frozen=True)
class TranslationConfig:
    source: Literal["train", "precomputed"] = "train"  # precomputed: copy images from precomputed_dir
    precomputed_dir: FilePath = "data/external/translated"  # <dir>/<dataset>/<target>/<image path of the manifest>
    seed: Seed = 0
    profile: str = "faithful"
    profiles: Annotated[dict[str, GanProfile], NonEmpty()] = field(default_factory=lambda: {"faithful": GanProfile()})
    targets: Annotated[dict[str, TargetSpec], NonEmpty()] = field(default_factory=_default_targets)
    # images per generator call when translating (may change rare pixels by 1/255)
    translate_batch_size: Annotated[int, Range(1, 1024)] = 4
    # key -> folder of a GAN trained earlier: gan_train@<key> copies it instead of training (translation/reuse.py)
    reuse: dict[str, Optional[FilePath]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.selected()  # params.yaml is valid as a whole, whatever the command
        unknown = sorted(set(self.reuse) - set(self.targets))
        if unknown:
            raise ConfigError(f"translation.reuse: unknown GAN keys {unknown}; defined in translation.targets: "
                              f"{sorted(self.targets)}")

    def selected(self, name: str | None = None) -> GanProfile:
        name = name or self.profile
        if name not in self.profiles:
            raise ConfigError(f"translation.profile: unknown profile {name!r}; defined: {sorted(self.profiles)}")
        return self.profiles[name]

    def target_key(self, dataset: str, target: str) -> str:
        """The ``targets`` key of (dataset, target); ConfigError if that GAN is not configured."""
        for key, spec in self.targets.items():
            if spec.dataset == dataset and spec.target == target:
                return key
        pairs = sorted(f"{s.dataset}:{s.target}" for s in self.targets.values())
        raise ConfigError(f"translation.targets: no entry for {dataset}:{target}; configured: {pairs}")

    def targets_of(self, dataset: str) -> list[str]:
        return sorted(s.target for s in self.targets.values() if s.dataset == dataset)
