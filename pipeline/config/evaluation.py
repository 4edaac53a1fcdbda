"""Schema of the ``eval`` section: depth evaluation on the extracted test frames (paper Tables 1-2).

``protocols`` names the evaluation preset per dataset (the order of masking, median scaling, clamping and
capping differs between the papers the tables copy numbers from; ``pipeline/evaluation/protocols.py``
documents each one and its source). ``caps_m`` are the "Max depth" columns: RobotCar 40 m and 60 m
(Table 1, ADDS), nuScenes 80 m (Table 2, md4all). ``scaling: none`` evaluates metric depth without the
per-image median ratio (velocity-supervised or GT-pose models, md4all's raw numbers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal

from pipeline.config.schema import ConfigError, NonEmpty, NonNegative, Positive, Range, Seed

#: the presets of ``pipeline.evaluation.protocols.PROTOCOLS`` (a test keeps the two lists equal)
ProtocolName = Literal["robotcar_adds", "robotcar_rnw", "nuscenes_md4all"]
#: per-distance abs_rel curve: bins of this width from 0 up to the largest published cap (md4all's 80 m)
BIN_WIDTH_M = 5.0
BINS_MAX_M = 80.0


def _default_bins() -> tuple[float, ...]:
    count = int(BINS_MAX_M / BIN_WIDTH_M)
    return tuple(BIN_WIDTH_M * i for i in range(count + 1))


@dataclass(frozen=True)
class EvalConfig:
    protocols: Annotated[dict[str, ProtocolName], NonEmpty()] = field(
        default_factory=lambda: {"robotcar": "robotcar_adds", "nuscenes": "nuscenes_md4all"}
    )  # dataset -> preset (robotcar_rnw: the RNW/STEPS order for the M* rows; needs the Mstar crop)
    caps_m: Annotated[dict[str, tuple[Positive, ...]], NonEmpty()] = field(
        default_factory=lambda: {"robotcar": (40.0, 60.0), "nuscenes": (80.0,)}
    )  # dataset -> "Max depth" caps in metres (whole numbers: they name the metrics, e.g. night.60m.abs_rel)
    scaling: Literal["median", "none"] = "median"  # none: metric models (velocity-supervised / GT poses)
    batch_size: Annotated[int, Range(1, 1024)] = 8  # images per forward pass (results do not depend on it)
    bins_m: tuple[NonNegative, ...] = field(default_factory=_default_bins)  # distance bin edges of the abs_rel curve
    # (input, prediction, GT) rows per condition in the figure
    qualitative_per_condition: Annotated[int, Range(0, 64)] = 2
    # also score the mean-GT-depth baseline: per cell of prior_cell_px pixels, the mean GT depth of the test
    # images of OTHER clusters of the same condition (pipeline/data/depth_prior.py, evaluation/clusters.py)
    mean_depth_baseline: bool = True
    prior_cell_px: Annotated[int, Range(1, 1024)] = 10  # side of the baseline's square cells at GT resolution
    # test-set clusters (cluster bootstrap, leave-one-cluster-out baseline): RobotCar stretches of this
    # travelled distance within a run; nuScenes clusters are scenes
    cluster_stretch_m: Positive = 100.0
    cluster_fallback_frames: Annotated[int, Range(1, 100_000)] = 10  # stretch of frames without a pose
    # bootstrap intervals of every mean metric (pipeline/evaluation/bootstrap.py)
    confidence: Annotated[float, Range(0, 1, low_open=True, high_open=True)] = 0.95
    bootstrap_resamples: Annotated[int, Range(1, 1_000_000)] = 2000
    bootstrap_seed: Seed = 0  # with the condition and cap: reruns give the same intervals
    # Table 1's "Monodepth2 + CycleGAN": challenging test images translated back to day by the GAN's G_B
    # (stage gan_translate_test) before the model sees them; day images, GT and pose evaluation unchanged
    test_time_translation: bool = False
    # also score the day test frames translated to each challenging condition by its GAN's G_A (stage
    # gan_translate_day_test), against the day frames' GT: conditions night_translated, day-rain_translated
    translated_day_test: bool = False

    def __post_init__(self) -> None:
        if self.batch_size < 1:
            raise ConfigError(f"eval.batch_size must be >= 1, got {self.batch_size}")
        if not 0 < self.confidence < 1:
            raise ConfigError(f"eval.confidence must be in (0, 1), got {self.confidence}")
        if self.bootstrap_resamples < 1:
            raise ConfigError(f"eval.bootstrap_resamples must be >= 1, got {self.bootstrap_resamples}")
        if self.prior_cell_px < 1 or self.cluster_fallback_frames < 1 or self.cluster_stretch_m <= 0:
            raise ConfigError("eval.prior_cell_px and eval.cluster_fallback_frames must be >= 1 and "
                              f"eval.cluster_stretch_m > 0, got {self.prior_cell_px}, "
                              f"{self.cluster_fallback_frames}, {self.cluster_stretch_m}")
        if self.qualitative_per_condition < 0:
            raise ConfigError(f"eval.qualitative_per_condition must be >= 0, got {self.qualitative_per_condition}")
        for dataset, caps in self.caps_m.items():
            if not caps:
                raise ConfigError(f"eval.caps_m.{dataset}: give at least one cap")
            if any(c <= 0 or c != int(c) for c in caps):
                raise ConfigError(f"eval.caps_m.{dataset}: caps must be positive whole metres, got {list(caps)}")
            if len(set(caps)) != len(caps):
                raise ConfigError(f"eval.caps_m.{dataset}: duplicate caps {list(caps)}")
        edges = list(self.bins_m)
        if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])) or edges[0] < 0:
            raise ConfigError(f"eval.bins_m: expected >= 2 increasing edges from >= 0, got {edges}")

    def protocol_of(self, dataset: str) -> str:
        if dataset not in self.protocols:
            raise ConfigError(f"eval.protocols: no protocol for dataset {dataset!r}; have {sorted(self.protocols)}")
        return self.protocols[dataset]

    def caps_of(self, dataset: str) -> tuple[float, ...]:
        """The caps of ``dataset``, ascending."""
        if dataset not in self.caps_m:
            raise ConfigError(f"eval.caps_m: no caps for dataset {dataset!r}; have {sorted(self.caps_m)}")
        return tuple(sorted(self.caps_m[dataset]))
