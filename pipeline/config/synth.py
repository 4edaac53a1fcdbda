"""Schema of the ``synth`` section (the embedded synthetic world)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal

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


#: what lies beyond the pavement on a side without buildings at the pavement line
OpenSide = Literal["none", "square", "car_park", "park"]


@dataclass(frozen=True)
class StreetTypeConfig:
    """One kind of street section (metres; ranges are ``[low, high]`` of uniform draws).  Building fields
    left null take the world-level ``building_*`` value."""

    weight: NonNegative = 1.0  # relative frequency of the type among the sections
    lanes_per_direction: Annotated[int, Range(1, 2)] = 1
    parking_m: Annotated[float, Range(0, 4)] = 2.0  # parking strip between the outer lane and the kerb (0: none)
    parked_car_probability: Probability = 0.55  # occupancy of a parking slot (drawn per traversal)
    pavement_m: PositiveRange = (2.0, 3.5)
    verge: Literal["grass", "paved"] = "grass"  # ground between the pavement and the buildings
    building_setback_m: NonNegativeRange | None = None  # behind the pavement
    building_width_m: PositiveRange | None = None
    building_depth_m: PositiveRange | None = None
    building_height_m: PositiveRange | None = None
    building_gap_m: NonNegativeRange | None = None
    open_side: OpenSide = "none"  # one side (drawn per section) is an open square, a car park or a park
    open_depth_m: NonNegativeRange = (30.0, 50.0)  # depth of the open space (buildings behind, except a park)
    tree_spacing_m: NonNegativeRange = (0.0, 0.0)  # street trees along the pavement ([0, 0]: none)
    lamp_spacing_m: PositiveRange = (22.0, 40.0)  # irregular: each gap drawn anew
    lamp_sides: Annotated[int, Range(1, 2)] = 2  # 1: lamps on one side of the section only


def _street_types() -> dict[str, StreetTypeConfig]:
    return {
        "residential": StreetTypeConfig(weight=0.3, parking_m=2.0, parked_car_probability=0.65,
                                        pavement_m=(1.8, 2.6), building_setback_m=(2.0, 7.0),
                                        building_width_m=(6.0, 12.0), building_height_m=(5.0, 10.0),
                                        building_gap_m=(0.0, 3.0), tree_spacing_m=(25.0, 60.0), lamp_sides=1),
        "narrow": StreetTypeConfig(weight=0.15, parking_m=0.0, pavement_m=(1.4, 2.2), verge="paved",
                                   building_setback_m=(0.0, 0.8), building_width_m=(5.0, 14.0),
                                   building_height_m=(7.0, 14.0), building_gap_m=(0.0, 1.0), lamp_sides=1),
        "boulevard": StreetTypeConfig(weight=0.25, lanes_per_direction=2, parking_m=2.5, parked_car_probability=0.5,
                                      pavement_m=(4.0, 6.0), verge="paved", building_setback_m=(0.0, 2.0),
                                      building_width_m=(12.0, 30.0), building_height_m=(14.0, 26.0),
                                      tree_spacing_m=(10.0, 16.0), lamp_spacing_m=(25.0, 35.0)),
        "square": StreetTypeConfig(weight=0.1, parking_m=0.0, pavement_m=(3.0, 5.0), verge="paved",
                                   open_side="square", open_depth_m=(25.0, 50.0), building_height_m=(10.0, 20.0)),
        "car_park": StreetTypeConfig(weight=0.1, parking_m=0.0, pavement_m=(2.0, 3.0), open_side="car_park",
                                     open_depth_m=(30.0, 60.0), parked_car_probability=0.6,
                                     building_height_m=(5.0, 9.0)),
        "park_edge": StreetTypeConfig(weight=0.1, parking_m=2.0, parked_car_probability=0.4, pavement_m=(2.0, 3.0),
                                      open_side="park", open_depth_m=(40.0, 90.0), tree_spacing_m=(14.0, 24.0)),
    }


@dataclass(frozen=True)
class TrafficConfig:
    """Parked and moving road users, drawn anew for every traversal of a street (per km of road)."""

    oncoming_per_km: Annotated[float, Range(0, 200)] = 14.0  # inner oncoming lane
    outer_lane_per_km: Annotated[float, Range(0, 200)] = 10.0  # each outer lane of two-lane sections
    moving_speed_mps: PositiveRange = (7.0, 13.0)
    van_share: Probability = 0.15  # of moving and parked vehicles
    bus_share: Probability = 0.08  # of moving vehicles
    # A vehicle ahead in the ego lane: it joins lead_far_m ahead, closes in at up to lead_closing_mps, keeps
    # pace at lead_gap_m (a slow +-lead_gap_wobble drift) for lead_hold_s, pulls away; then none for lead_free_s
    lead_hold_s: PositiveRange = (8.0, 30.0)
    lead_free_s: PositiveRange = (20.0, 70.0)
    lead_gap_m: PositiveRange = (9.0, 30.0)
    lead_gap_wobble: Annotated[float, Range(0, 0.5)] = 0.2
    lead_far_m: Positive = 90.0
    lead_closing_mps: Positive = 3.5
    pedestrians_per_km: Annotated[float, Range(0, 1000)] = 30.0  # per pavement
    cyclists_per_km: Annotated[float, Range(0, 200)] = 5.0  # per direction, where there is no parking strip


@dataclass(frozen=True)
class WorldConfig:
    """Layout of the procedural street (metres).  Ranges are ``[low, high]`` of a uniform draw."""

    street_types: Annotated[dict[str, StreetTypeConfig], NonEmpty()] = field(default_factory=_street_types)
    section_length_m: PositiveRange = (80.0, 250.0)  # junctions (side streets) this far apart
    side_street_half_width_m: PositiveRange = (3.5, 5.5)
    side_street_pavement_m: PositiveRange = (1.5, 3.0)
    side_street_length_m: PositiveRange = (50.0, 120.0)  # buildings line it this far from the main road
    cross_junction_probability: Probability = 0.4  # side streets on both sides (else one side)
    turn_probability: Probability = 0.6  # a section holds a turn
    turn_angle_deg: PositiveRange = (15.0, 40.0)
    turn_radius_m: PositiveRange = (45.0, 150.0)
    max_heading_deg: Annotated[float, Range(0, 60)] = 45.0  # the centre line y = c(x) keeps |heading| below
    max_grade: Annotated[float, Range(0, 0.1)] = 0.04  # ground slope (rise per metre)
    grade_length_m: PositiveRange = (60.0, 220.0)  # constant-grade pieces...
    vertical_curve_m: Positive = 40.0  # ...joined by parabolic vertical curves this long
    lane_width_m: Annotated[float, Range(2, 5)] = 3.5
    kerb_height_m: Annotated[float, Range(0, 1)] = 0.14
    building_width_m: PositiveRange = (7.0, 22.0)
    building_depth_m: PositiveRange = (8.0, 16.0)
    building_height_m: PositiveRange = (6.0, 22.0)
    building_setback_m: NonNegativeRange = (0.3, 5.0)
    building_gap_m: NonNegativeRange = (0.0, 5.0)
    lamp_dead_probability: Probability = 0.12
    margin_m: NonNegative = 220.0  # world built this far beyond the driven route (view distance)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)

    def __post_init__(self) -> None:
        if not any(t.weight > 0 for t in self.street_types.values()):
            raise ConfigError("synth world.street_types: give at least one type a weight > 0")


@dataclass(frozen=True)
class DriveConfig:
    """How the ego vehicle moves (paper-like urban driving: 5-15 m/s).  The ego keeps to the inner lane
    on the dataset's side of the road (left-hand traffic: RobotCar, Singapore; right-hand: Boston)."""

    speed_mps: PositiveRange = (5.0, 15.0)
    speed_period_s: Positive = 9.0  # period of the smooth speed oscillation
    lane_centre_m: Annotated[float, Range(0, 20)] = 1.75  # ego lane centre's distance from the centre line
    lane_wobble_m: Annotated[float, Range(0, 2)] = 0.25  # slow lateral wander within the lane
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
    camera_hz: Positive = 16.0  # Bumblebee XB3 rate (docs/reference/raw_formats.md §A4)
    lidar_hz: Positive = 50.0  # LMS-151 rate
    lidar_margin_s: NonNegative = 5.0  # laser scans and poses extend this far beyond the first/last frame
    ins_hz: Positive = 50.0
    distortion_k1: Annotated[float, Range(-0.5, 0.5)] = -0.06  # mild barrel distortion of the synthetic lens
    distortion_k2: Annotated[float, Range(-0.5, 0.5)] = 0.01
    stop_s: NonNegative = 0.0  # an optional stop (speed 0) this long in chunk 2 of each run, for static-frame tests
    # The test chunk as this many stretches of the route, each with its own laser coverage, separated by at
    # least test_stretch_gap_m of unrendered driving (independent samples of the street)
    test_stretches: PositiveInt = 1
    test_stretch_gap_m: NonNegative = 150.0

    def __post_init__(self) -> None:
        if self.chunks < 2:
            raise ConfigError(f"synth robotcar.chunks must be >= 2 (training + test chunks), got {self.chunks}")
        if self.frames_per_chunk < 1:
            raise ConfigError(f"synth robotcar.frames_per_chunk must be >= 1, got {self.frames_per_chunk}")
        if self.test_frames is not None and self.test_frames < 1:
            raise ConfigError(f"synth robotcar.test_frames must be >= 1 or null, got {self.test_frames}")
        n_test = self.frames_per_chunk if self.test_frames is None else self.test_frames
        if self.test_stretches > n_test:
            raise ConfigError(f"synth robotcar.test_stretches ({self.test_stretches}) exceeds the test frames "
                              f"({n_test})")


@dataclass(frozen=True)
class NuScenesSynthConfig:
    scenes_per_condition: dict[str, NonNegativeInt] = field(default_factory=lambda: {"train": 2, "val": 1})
    keyframes_per_scene: PositiveInt = 6
    camera_hz: Positive = 12.0  # CAM_FRONT rate; keyframes every 6th frame (2 Hz)
    camera_offset_us: Annotated[int, Range(-40000, 40000)] = 12000  # camera exposure lags the lidar keyframe time
    lidar_azimuth_steps: Annotated[int, Range(16)] = 1084  # HDL-32E at 20 Hz: ~0.33 deg azimuth steps
    lidar_max_range_m: Positive = 80.0
    jpeg_quality: Annotated[int, Range(1, 100)] = 92
    night_rain_share: Probability = 0.25  # of the night scenes of each split: rainy nights (described "Night, rain")
    singapore_share: Probability = 0.5  # of the streets: in Singapore (left-hand traffic), else Boston

    def __post_init__(self) -> None:
        if set(self.scenes_per_condition) != {"train", "val"}:
            raise ConfigError(f"synth nuscenes.scenes_per_condition: give train and val scene counts (>= 0), "
                              f"got {self.scenes_per_condition}")
        if self.camera_hz % 2:
            raise ConfigError(f"synth nuscenes.camera_hz: {self.camera_hz:g} must be a whole multiple of the 2 Hz "
                              "keyframe rate")


@dataclass(frozen=True)
class RenderConfig:
    """Quality knobs of the renderer (pipeline/synthetic/render.py).  Every physical effect is on at every
    setting; cheaper settings trade accuracy (fewer shadowed lamps, fewer blur taps, coarser glare)."""

    shadowed_lamps: Annotated[int, Range(1, 32)] = 4  # per surface point, the K nearest lamps cast shadow rays
    lamp_reach_m: Annotated[float, Range(5, 1000)] = 120.0  # lamps farther than this from the camera are ignored
    motion_blur_taps: Annotated[int, Range(2, 64)] = 8  # most samples along the optical flow over the exposure
    glare_downsample: Annotated[int, Range(1, 16)] = 4  # the wide glare tails are computed at 1/this resolution
    glossy_downsample: Annotated[int, Range(1, 16)] = 2  # glossy wet-road reflections are blurred at 1/this


@dataclass(frozen=True)
class SynthProfile:
    # render at this fraction of native size, then upsample (recorded)
    render_scale: Annotated[float, Range(0, 1, low_open=True)] = 0.4
    robotcar: RobotCarSynthConfig = field(default_factory=RobotCarSynthConfig)
    nuscenes: NuScenesSynthConfig = field(default_factory=NuScenesSynthConfig)
    render: RenderConfig = field(default_factory=RenderConfig)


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
