"""Schema of the ``synth`` section (the embedded synthetic world)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

from pipeline.config.schema import (
    ConfigError,
    NonEmpty,
    NonNegative,
    NonNegativeInt,
    Ordered,
    Positive,
    PositiveInt,
    Probability,
    Range,
    Seed,
    Workers,
)

#: a [low, high] draw of positive sizes / of non-negative offsets (metres)
PositiveRange = Annotated[tuple[Positive, Positive], Ordered()]
NonNegativeRange = Annotated[tuple[NonNegative, NonNegative], Ordered()]


@dataclass(frozen=True)
class WorldConfig:
    """Layout of the procedural street (metres).  Ranges are ``[low, high]`` of a uniform draw."""

    road_half_width_m: Positive = 6.0  # two 3.5 m lanes... plus a 2 m parking strip each side, halved
    pavement_width_m: Positive = 3.5
    kerb_height_m: Annotated[float, Range(0, 1)] = 0.14
    curve_amplitude_m: NonNegative = 14.0  # centre line y = A sin(2 pi x / L) + 0.35 A sin(2 pi x / 0.41 L)
    curve_wavelength_m: Positive = 420.0
    building_width_m: PositiveRange = (7.0, 22.0)
    building_depth_m: PositiveRange = (8.0, 16.0)
    building_height_m: PositiveRange = (6.0, 22.0)
    building_setback_m: NonNegativeRange = (0.3, 5.0)
    building_gap_m: NonNegativeRange = (0.0, 5.0)
    parked_car_probability: Probability = 0.55
    lamp_spacing_m: Annotated[float, Range(1)] = 28.0
    trees_per_lamp_gap: Annotated[int, Range(0, 20)] = 2
    moving_cars_per_km: Annotated[float, Range(0, 200)] = 14.0
    moving_speed_mps: PositiveRange = (7.0, 13.0)
    oncoming_lane_offset_m: NonNegative = 1.75  # lane centre of oncoming traffic (left of the centre line)
    moving_span_m: NonNegative = 300.0  # extra road length populated with traffic beyond the route
    margin_m: NonNegative = 220.0  # world built this far beyond the driven route (view distance)


@dataclass(frozen=True)
class DriveConfig:
    """How the ego vehicle moves (paper-like urban driving: 5-15 m/s, gentle turns)."""

    speed_mps: PositiveRange = (5.0, 15.0)
    speed_period_s: Positive = 9.0  # period of the smooth speed oscillation
    lane_offset_m: Annotated[float, Range(-20, 20)] = -1.75  # ego lane centre: right of the centre line
    camera_height_m: Annotated[float, Range(0.2, 10)] = 1.5
    yaw_wobble_rad: Annotated[float, Range(0, 0.5)] = 0.006  # lane-keeping wobble amplitude
    pitch_wobble_rad: Annotated[float, Range(0, 0.5)] = 0.003  # suspension pitch amplitude


@dataclass(frozen=True)
class RobotCarSynthConfig:
    runs: Annotated[dict[str, str], NonEmpty()] = field(
        default_factory=lambda: {"day": "2014-12-09-13-21-02", "night": "2014-12-16-18-44-24"})
    chunks: Annotated[int, Range(2)] = 6
    frames_per_chunk: PositiveInt = 30  # frames of every training chunk (and of the test chunk unless test_frames)
    test_frames: PositiveInt | None = None  # frames of the last (test) chunk; null = frames_per_chunk
    camera_hz: Positive = 16.0  # Bumblebee XB3 rate (formats.md A4)
    lidar_hz: Positive = 50.0  # LMS-151 rate
    lidar_margin_s: NonNegative = 5.0  # laser scans and poses extend this far beyond the first/last frame
    ins_hz: Positive = 50.0
    distortion_k1: Annotated[float, Range(-0.5, 0.5)] = -0.06  # mild barrel distortion of the synthetic lens
    distortion_k2: Annotated[float, Range(-0.5, 0.5)] = 0.01
    stop_s: NonNegative = 0.0  # an optional stop (speed 0) this long in chunk 2 of each run, for static-frame tests

    def __post_init__(self) -> None:
        if self.chunks < 2:
            raise ConfigError(f"synth robotcar.chunks must be >= 2 (training + test chunks), got {self.chunks}")
        if self.frames_per_chunk < 1:
            raise ConfigError(f"synth robotcar.frames_per_chunk must be >= 1, got {self.frames_per_chunk}")
        if self.test_frames is not None and self.test_frames < 1:
            raise ConfigError(f"synth robotcar.test_frames must be >= 1 or null, got {self.test_frames}")


@dataclass(frozen=True)
class NuScenesSynthConfig:
    scenes_per_condition: dict[str, NonNegativeInt] = field(default_factory=lambda: {"train": 2, "val": 1})
    keyframes_per_scene: PositiveInt = 6
    camera_hz: Positive = 12.0  # CAM_FRONT rate; keyframes every 6th frame (2 Hz)
    camera_offset_us: Annotated[int, Range(-40000, 40000)] = 12000  # camera exposure lags the lidar keyframe time
    lidar_azimuth_steps: Annotated[int, Range(16)] = 1084  # HDL-32E at 20 Hz: ~0.33 deg azimuth steps
    lidar_max_range_m: Positive = 80.0
    jpeg_quality: Annotated[int, Range(1, 100)] = 92

    def __post_init__(self) -> None:
        if set(self.scenes_per_condition) != {"train", "val"}:
            raise ConfigError(f"synth nuscenes.scenes_per_condition: give train and val scene counts (>= 0), "
                              f"got {self.scenes_per_condition}")
        if self.camera_hz % 2:
            raise ConfigError(f"synth nuscenes.camera_hz: {self.camera_hz:g} must be a whole multiple of the 2 Hz "
                              "keyframe rate")


@dataclass(frozen=True)
class SynthProfile:
    # render at this fraction of native size, then upsample (recorded)
    render_scale: Annotated[float, Range(0, 1, low_open=True)] = 0.4
    robotcar: RobotCarSynthConfig = field(default_factory=RobotCarSynthConfig)
    nuscenes: NuScenesSynthConfig = field(default_factory=NuScenesSynthConfig)


@dataclass(frozen=True)
class SynthConfig:
    seed: Seed = 0
    profile: str = "default"
    workers: Workers = 2
    world: WorldConfig = field(default_factory=WorldConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    profiles: Annotated[dict[str, SynthProfile], NonEmpty()] = field(
        default_factory=lambda: {"default": SynthProfile()})

    def __post_init__(self) -> None:
        self.selected()  # params.yaml is valid as a whole, whatever the command

    def selected(self, name: str | None = None) -> SynthProfile:
        name = name or self.profile
        if name not in self.profiles:
            raise ConfigError(f"synth.profile: unknown profile {name!r}; defined: {sorted(self.profiles)}")
        return self.profiles[name]
