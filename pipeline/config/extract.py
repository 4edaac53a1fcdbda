"""Schema of the ``extract`` section (raw dataset trees -> frame manifests)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal

from pipeline.config.schema import (
    ConfigError,
    FilePath,
    NonEmpty,
    NonNegative,
    NonNegativeInt,
    PositiveInt,
    Range,
    Workers,
)


@dataclass(frozen=True)
class CropSetting:
    """A crop of the undistorted 1280x960 RobotCar image, then a resize to the network size."""

    crop: tuple[NonNegativeInt, NonNegativeInt, PositiveInt, PositiveInt]  # x0, y0, width, height (pixels)
    size: tuple[PositiveInt, PositiveInt]  # output width, height

    def __post_init__(self) -> None:
        x0, y0, w, h = self.crop
        if x0 + w > 1280 or y0 + h > 960:  # the undistorted Bumblebee XB3 image (docs/reference/raw_formats.md §A4)
            raise ConfigError(f"extract.robotcar.settings: crop {list(self.crop)} must lie inside the 1280x960 image")


def _robotcar_settings() -> dict[str, CropSetting]:
    return {
        "M": CropSetting((0, 160, 1280, 640), (512, 256)),  # ADDS: rows 160-800, full width
        "Mstar": CropSetting((64, 160, 1152, 640), (576, 320)),  # RNW/STEPS: centre 1152x640
        "paper": CropSetting((64, 144, 1152, 672), (576, 320)),  # the paper's "1152x672" (anisotropic)
    }


@dataclass(frozen=True)
class RobotCarExtractConfig:
    root: FilePath = "data/raw/synthetic/robotcar"  # raw RobotCar root (real: where the tars were unpacked)
    runs: Annotated[dict[str, Literal["day-clear", "night", "day-rain"]], NonEmpty()] = field(
        default_factory=lambda: {"2014-12-09-13-21-02": "day-clear", "2014-12-16-18-44-24": "night"}
    )  # run folder -> condition
    setting: str = "M"
    settings: Annotated[dict[str, CropSetting], NonEmpty()] = field(default_factory=_robotcar_settings)
    train_chunks: Annotated[tuple[PositiveInt, ...], NonEmpty()] = (1, 2, 3, 4, 5)
    test_chunks: Annotated[tuple[PositiveInt, ...], NonEmpty()] = (6,)
    static_threshold_m: NonNegative = 0.1  # drop train frames moving <= this to the next frame (ADDS)
    motion_source: Literal["vo", "ins"] = "vo"  # poses for the static filter and T_world_cam
    test_list: dict[str, str] = field(default_factory=dict)  # run -> community test list file
    test_list_format: Literal["rnw", "adds"] = "rnw"  # RNW/STEPS timestamps, or ADDS indices
    adds_mapping: dict[str, str] = field(default_factory=dict)  # run -> ADDS index->timestamp mapping
    # names of an ADDS list missing from the mapping: error (count, prefixes) | skip (score the mapped ones)
    adds_unmapped: Literal["error", "skip"] = "error"
    # run -> folder of ADDS's released test images (day_val_451, night_val_411); GT in <folder>_gt
    adds_release: dict[str, str] = field(default_factory=dict)
    released_gt: dict[str, str] = field(default_factory=dict)  # run -> folder of released GT depth
    released_gt_format: Literal["adds_png", "npy"] = "npy"
    test_stride: PositiveInt = 1  # without a list: every k-th frame of the test chunks
    # lms_front accumulation window, +- seconds (RNW/md4all)
    gt_window_s: Annotated[float, Range(0, 60, low_open=True)] = 4.0
    gt_pose_source: Literal["ins", "vo"] = "ins"
    workers: Workers = 2
    skip_corrupt: bool = False  # drop frames whose raw files are missing or corrupt (listed in summary.json)

    def __post_init__(self) -> None:
        if self.setting not in self.settings:
            raise ConfigError(f"extract.robotcar.setting: {self.setting!r} is not one of settings "
                              f"{sorted(self.settings)}")
        both = sorted(set(self.train_chunks) & set(self.test_chunks))
        if both:
            raise ConfigError(f"extract.robotcar: chunks {both} are in both train_chunks and test_chunks")


@dataclass(frozen=True)
class NuScenesExtractConfig:
    root: FilePath = "data/raw/synthetic/nuscenes"  # nuScenes dataroot (holds v1.0-trainval/, samples/, sweeps/)
    version: Annotated[str, NonEmpty()] = "v1.0-trainval"
    size: tuple[PositiveInt, PositiveInt] = (576, 320)  # md4all network size (width, height)
    min_speed_mps: NonNegative = 0.5  # md4all static filter for the depth-training subset
    lidar_min_dist_m: NonNegative = 1.0  # devkit map_pointcloud_to_image min_dist
    workers: Workers = 2
    skip_corrupt: bool = False  # drop frames whose raw files are missing or corrupt (listed in summary.json)


@dataclass(frozen=True)
class ExtractConfig:
    robotcar: RobotCarExtractConfig = field(default_factory=RobotCarExtractConfig)
    nuscenes: NuScenesExtractConfig = field(default_factory=NuScenesExtractConfig)
