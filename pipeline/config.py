"""Typed, frozen configuration parsed once from ``params.yaml``.

``params.yaml`` is the single source of truth.  :func:`load_params` reads it, applies ``--set``
overrides (the ``dvc exp run -S key=value`` syntax) and builds frozen dataclasses; an unknown key or a
value of the wrong type raises :class:`ConfigError` naming the key and what is allowed.

This module imports nothing else of ours (it sits beside ``utils`` in the layer rules).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml


class ConfigError(ValueError):
    """A params file or override that does not match the schema."""


# --------------------------------------------------------------------------------------------------
# Schema
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorldConfig:
    """Layout of the procedural street (metres).  Ranges are ``[low, high]`` of a uniform draw."""

    road_half_width_m: float = 6.0  # two 3.5 m lanes... plus a 2 m parking strip each side, halved
    pavement_width_m: float = 3.5
    kerb_height_m: float = 0.14
    curve_amplitude_m: float = 14.0  # centre line y = A sin(2 pi x / L) + 0.35 A sin(2 pi x / 0.41 L)
    curve_wavelength_m: float = 420.0
    building_width_m: tuple[float, float] = (7.0, 22.0)
    building_depth_m: tuple[float, float] = (8.0, 16.0)
    building_height_m: tuple[float, float] = (6.0, 22.0)
    building_setback_m: tuple[float, float] = (0.3, 5.0)
    building_gap_m: tuple[float, float] = (0.0, 5.0)
    parked_car_probability: float = 0.55
    lamp_spacing_m: float = 28.0
    trees_per_lamp_gap: int = 2
    moving_cars_per_km: float = 14.0
    moving_speed_mps: tuple[float, float] = (7.0, 13.0)
    oncoming_lane_offset_m: float = 1.75  # lane centre of oncoming traffic (left of the centre line)
    moving_span_m: float = 300.0  # extra road length populated with traffic beyond the route
    margin_m: float = 220.0  # world built this far beyond the driven route (view distance)


@dataclass(frozen=True)
class DriveConfig:
    """How the ego vehicle moves (paper-like urban driving: 5-15 m/s, gentle turns)."""

    speed_mps: tuple[float, float] = (5.0, 15.0)
    speed_period_s: float = 9.0  # period of the smooth speed oscillation
    lane_offset_m: float = -1.75  # ego lane centre: right of the centre line
    camera_height_m: float = 1.5
    yaw_wobble_rad: float = 0.006  # lane-keeping wobble amplitude
    pitch_wobble_rad: float = 0.003  # suspension pitch amplitude


@dataclass(frozen=True)
class RobotCarSynthConfig:
    runs: dict[str, str] = field(default_factory=lambda: {"day": "2014-12-09-13-21-02", "night": "2014-12-16-18-44-24"})
    chunks: int = 6
    frames_per_chunk: int = 30
    camera_hz: float = 16.0  # Bumblebee XB3 rate (formats.md A4)
    lidar_hz: float = 50.0  # LMS-151 rate
    lidar_margin_s: float = 5.0  # laser scans and poses extend this far beyond the first/last frame
    ins_hz: float = 50.0
    distortion_k1: float = -0.06  # mild barrel distortion of the synthetic lens
    distortion_k2: float = 0.01
    stop_s: float = 0.0  # an optional stop (speed 0) this long in chunk 2 of each run, for static-frame tests


@dataclass(frozen=True)
class NuScenesSynthConfig:
    scenes_per_condition: dict[str, int] = field(default_factory=lambda: {"train": 2, "val": 1})
    keyframes_per_scene: int = 6
    camera_hz: float = 12.0  # CAM_FRONT rate; keyframes every 6th frame (2 Hz)
    camera_offset_us: int = 12000  # camera exposure lags the lidar keyframe time
    lidar_azimuth_steps: int = 1084  # HDL-32E at 20 Hz: ~0.33 deg azimuth steps
    lidar_max_range_m: float = 80.0
    jpeg_quality: int = 92


@dataclass(frozen=True)
class SynthProfile:
    render_scale: float = 0.4  # render at this fraction of native size, then upsample (recorded)
    robotcar: RobotCarSynthConfig = field(default_factory=RobotCarSynthConfig)
    nuscenes: NuScenesSynthConfig = field(default_factory=NuScenesSynthConfig)


@dataclass(frozen=True)
class SynthConfig:
    seed: int = 0
    profile: str = "default"
    workers: int = 2
    world: WorldConfig = field(default_factory=WorldConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    profiles: dict[str, SynthProfile] = field(default_factory=lambda: {"default": SynthProfile()})

    def selected(self, name: str | None = None) -> SynthProfile:
        name = name or self.profile
        if name not in self.profiles:
            raise ConfigError(f"synth.profile: unknown profile {name!r}; defined: {sorted(self.profiles)}")
        return self.profiles[name]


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


@dataclass(frozen=True)
class Params:
    """The whole of params.yaml.  Each stage reads only its own section."""

    synth: SynthConfig = field(default_factory=SynthConfig)
    extract: ExtractConfig = field(default_factory=ExtractConfig)


# --------------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------------


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping for {tp.__name__}, got {type(value).__name__}")
        return build(tp, value, key)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{key}: invalid value {value!r}")
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"{key}: {value!r} is not one of {list(args)}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {value!r}")
        return {str(k): _convert(v, args[1], f"{key}.{k}") for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise ConfigError(f"{key}: unsupported schema type {_type_name(tp)}")


def build(cls: type, data: dict, prefix: str = "") -> Any:
    """Build dataclass ``cls`` from ``data``; unknown keys and wrong types raise ConfigError."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        where = prefix or "params"
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {names}")
    kwargs = {}
    for name in names:
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], f"{prefix}.{name}" if prefix else name)
    return cls(**kwargs)


def to_dict(obj: Any) -> Any:
    """Plain-data view of a config object (for checkpoints and manifest metadata)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def apply_override(data: dict, assignment: str) -> None:
    """Apply one ``a.b.c=value`` override in place (value parsed as YAML, like ``dvc exp run -S``)."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected key=value")
    key, raw = assignment.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"--set {assignment!r}: empty key")
    value = yaml.safe_load(raw) if raw.strip() else ""
    node = data
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(f"--set {key}: {'.'.join(parts[: i + 1])} is not a section")
        node = nxt
    node[parts[-1]] = value


def load_params(path: str | Path = "params.yaml", overrides: typing.Sequence[str] = ()) -> Params:
    """Read ``path``, apply overrides and return the typed :class:`Params`."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: params file not found (pass --params PATH)")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    for assignment in overrides:
        apply_override(data, assignment)
    try:
        return build(Params, data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
