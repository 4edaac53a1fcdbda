"""Schema of the ``pairs`` section (easy/hard training pairs, paper §3.2.1 and §4.2).

The trainer draws each sample's hard view from {identity, each translated condition} with these
relative weights, so that conditions are uniformly distributed within a minibatch (paper §4.2: "The
input images from different scenarios are uniformly distributed within a minibatch").
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.config.schema import ConfigError, NonNegative, Seed

IDENTITY_VIEW = "identity"
#: the hard views a pair can draw: the day image itself or one of the CycleGAN targets (translation.targets)
VIEWS = (IDENTITY_VIEW, "night", "rain")


@dataclass(frozen=True)
class PairsDatasetConfig:
    hard_views: dict[str, NonNegative] = field(default_factory=lambda: {IDENTITY_VIEW: 1.0})  # view -> relative weight

    def __post_init__(self) -> None:
        if not self.hard_views:
            raise ConfigError("pairs.<dataset>.hard_views: empty; give at least identity: 1")
        unknown = sorted(set(self.hard_views) - set(VIEWS))
        if unknown:
            raise ConfigError(f"hard_views: unknown view(s) {unknown}; allowed: {list(VIEWS)}")
        if any(w < 0 for w in self.hard_views.values()) or sum(self.hard_views.values()) <= 0:
            raise ConfigError(f"pairs.<dataset>.hard_views: weights must be >= 0 with a positive sum, "
                              f"got {self.hard_views}")

    def probabilities(self) -> dict[str, float]:
        """The weights normalised to sum to 1, in a fixed (sorted) order."""
        total = sum(self.hard_views.values())
        return {k: self.hard_views[k] / total for k in sorted(self.hard_views)}

    def conditions(self) -> list[str]:
        """Translated conditions this dataset's pairs need (weight > 0), sorted."""
        return sorted(k for k, w in self.hard_views.items() if k != IDENTITY_VIEW and w > 0)


@dataclass(frozen=True)
class PairsConfig:
    seed: Seed = 0  # seed of the per-minibatch hard-view draw (recorded in the pair manifest)
    robotcar: PairsDatasetConfig = field(
        default_factory=lambda: PairsDatasetConfig({IDENTITY_VIEW: 1.0, "night": 1.0})
    )
    nuscenes: PairsDatasetConfig = field(
        default_factory=lambda: PairsDatasetConfig({IDENTITY_VIEW: 1.0, "night": 1.0, "rain": 1.0})
    )

    def of(self, dataset: str) -> PairsDatasetConfig:
        if dataset not in ("robotcar", "nuscenes"):
            raise ConfigError(f"pairs: unknown dataset {dataset!r}; expected robotcar or nuscenes")
        return getattr(self, dataset)
