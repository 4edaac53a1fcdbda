"""Schema of the ``extract`` section (raw dataset trees -> frame manifests)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class CropSetting:
    """A crop of the undistorted 1280x960 RobotCar image, then a resize to the network size."""

    crop: tuple[int, int, int, int]  # x0, y0, width, height (pixels)
    size: tuple[int, int]  # output width, height


def _robotcar_settings() -> dict[str, CropSetting]:
    return {
        "M": CropSetting((0, 160, 1280, 640), (512, 256)),  # ADDS: rows 160-800, full width
        "Mstar": CropSetting((64, 160, 1152, 640), (576, 320)),  # RNW/STEPS: centre 1152x640
        "paper": CropSetting((64, 144, 1152, 672), (576, 320)),  # the paper's "1152x672" (anisotropic)
    }


@dataclass(frozen=True)
class RobotCarExtractConfig:
    root: str = "data/raw/synthetic/robotcar"  # raw RobotCar root (real: where the tars were unpacked)
    runs: dict[str, str] = field(
        default_factory=lambda: {"2014-12-09-13-21-02": "day-clear", "2014-12-16-18-44-24": "night"}
    )  # run folder -> condition
    setting: str = "M"
    settings: dict[str, CropSetting] = field(default_factory=_robotcar_settings)
    train_chunks: tuple[int, ...] = (1, 2, 3, 4, 5)
    test_chunks: tuple[int, ...] = (6,)
    static_threshold_m: float = 0.1  # drop train frames moving <= this to the next frame (ADDS)
    motion_source: Literal["vo", "ins"] = "vo"  # poses for the static filter and T_world_cam
    test_list: dict[str, str] = field(default_factory=dict)  # run -> community test list file
    test_list_format: Literal["rnw", "adds"] = "rnw"  # RNW/STEPS timestamps, or ADDS indices
    adds_mapping: dict[str, str] = field(default_factory=dict)  # run -> ADDS index->timestamp mapping
    released_gt: dict[str, str] = field(default_factory=dict)  # run -> folder of released GT depth
    released_gt_format: Literal["adds_png", "npy"] = "npy"
    test_stride: int = 1  # without a list: every k-th frame of the test chunks
    gt_window_s: float = 4.0  # lms_front accumulation window, +- seconds (RNW/md4all)
    gt_pose_source: Literal["ins", "vo"] = "ins"
    workers: int = 2


@dataclass(frozen=True)
class NuScenesExtractConfig:
    root: str = "data/raw/synthetic/nuscenes"  # nuScenes dataroot (holds v1.0-trainval/, samples/, sweeps/)
    version: str = "v1.0-trainval"
    size: tuple[int, int] = (576, 320)  # md4all network size (width, height)
    min_speed_mps: float = 0.5  # md4all static filter for the depth-training subset
    lidar_min_dist_m: float = 1.0  # devkit map_pointcloud_to_image min_dist
    workers: int = 2


@dataclass(frozen=True)
class ExtractConfig:
    robotcar: RobotCarExtractConfig = field(default_factory=RobotCarExtractConfig)
    nuscenes: NuScenesExtractConfig = field(default_factory=NuScenesExtractConfig)
