"""Schema of the ``realism`` section: how many paired renders the synthetic world's realism figures and the
translation score use (figure definitions: ``pipeline/synthetic/realism.py``, ``pipeline/translation/score.py``).

Paired renders are one frame rendered under several conditions; they exist only for the synthetic world.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

from pipeline.config.schema import ConfigError, Positive, Range

DATASETS = ("robotcar", "nuscenes")


@dataclass(frozen=True)
class RealismConfig:
    # frames per dataset, spread over the drives, rendered day / night (twice: two noise seeds) / rain, and
    # the renderer's decomposition of each, for the realism figures of synth_check
    check_frames: Annotated[int, Range(2, 1000)] = 6
    # day TEST frames per dataset rendered under every target condition for the translation score
    score_frames: Annotated[int, Range(1, 1000)] = 8
    # depth maps per dataset (evenly spaced) read for the depth-spread and mean-depth-prior figures
    depth_frames: Annotated[int, Range(2, 100000)] = 200
    # the mean-depth prior (pipeline/data/depth_prior.py): square cells of this many GT pixels, RobotCar
    # clusters of this travelled distance (nuScenes: scenes), GT capped per dataset (metres)
    prior_cell_px: Annotated[int, Range(1, 1000)] = 10
    prior_stretch_m: Positive = 100.0
    prior_cap_m: dict[str, Positive] = field(default_factory=lambda: {"robotcar": 60.0, "nuscenes": 80.0})

    def __post_init__(self) -> None:
        unknown = sorted(set(self.prior_cap_m) - set(DATASETS))
        if unknown:
            raise ConfigError(f"realism.prior_cap_m: unknown dataset(s) {unknown}; allowed: {list(DATASETS)}")
