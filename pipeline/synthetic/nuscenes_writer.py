"""Render the synthetic nuScenes scenes and write them through :mod:`nuscenes_format`.

Every scene has its own drive and its own traffic (parked cars, moving vehicles, pedestrians, the
vehicle ahead).  Train scenes: every condition, each scene its own street.  Val scenes: for each val
street, a day-clear, a night and a day-rain scene drive the same stretch of it (same buildings and lamps,
other cars, other poses), so the val conditions are compared on the same streets.  Streets are in Boston
(right-hand traffic) or Singapore (left-hand), ``singapore_share`` of them.  A ``night_rain_share`` of the
night scenes of each split are rainy nights: rendered as ``night-rain``, described "Night, rain, ...", which
the nuScenes condition rule (and md4all) counts as night.

Ego poses are written with z = 0, as in real nuScenes (its map frame has no height): the rendered world
has slopes, so the recorded poses miss the vertical motion, as real ones do.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.config import SynthConfig, SynthProfile
from pipeline.synthetic import nuscenes_format as nf
from pipeline.synthetic.lidar import cast_lidar
from pipeline.synthetic.render import render_view
from pipeline.synthetic.street import build_street
from pipeline.synthetic.traffic import build_traffic
from pipeline.synthetic.trajectory import Drive, DriveSpec, drive_spec
from pipeline.synthetic.world import Street, World
from pipeline.utils.hashing import stable_seed

#: location -> traffic side (+1 left-hand, -1 right-hand), vehicle and UTC offset of its log names
LOCATIONS = {
    "boston-seaport": (-1, "n008", "-0400"),
    "singapore-onenorth": (1, "n015", "+0800"),
    "singapore-queenstown": (1, "n015", "+0800"),
    "singapore-hollandvillage": (1, "n015", "+0800"),
}
SINGAPORE = ("singapore-onenorth", "singapore-queenstown", "singapore-hollandvillage")
DESCRIPTIONS = {
    "day-clear": "Synthetic streets, junctions, parked cars, traffic, pedestrians",
    "night": "Night, synthetic streets, street lamps, traffic",
    "night-rain": "Night, rain, synthetic streets, wet road, street lamps",
    "day-rain": "Rain, synthetic streets, wet road, traffic",
}
START_HOUR = {"day-clear": 11, "night": 20, "day-rain": 14}
_EPOCH_US = 1_533_000_000 * 1_000_000  # 2018-07-31, within the nuScenes collection period
_LEAD_SWEEPS = 1  # camera sweeps before the first keyframe, so it has a previous frame
_X_START = 20.0  # centre-line abscissa of every scene's start (val scenes of a street start at the same place)


@dataclass(frozen=True)
class ScenePlanEntry:
    spec: nf.SceneSpec
    world_key: str  # the street (shared by the val scenes of every condition)
    drive: DriveSpec
    start_us: int  # timestamp of scene time tau = 0
    render_condition: str  # the renderer's condition (night-rain for rainy nights)


@dataclass(frozen=True, eq=False)
class NuScenesPlan:
    streets: dict[str, Street]
    worlds: dict[str, World]  # per scene name: its street with its traffic
    drives: dict[str, Drive]  # per scene name
    scenes: tuple[ScenePlanEntry, ...]
    profile: SynthProfile
    seed: int

    def world_of(self, entry: ScenePlanEntry) -> World:
        return self.worlds[entry.spec.name]

    def drive(self, entry: ScenePlanEntry) -> Drive:
        return self.drives[entry.spec.name]


def evenly_chosen(index: int, share: float) -> bool:
    """Is item ``index`` among the ``share`` of a series chosen evenly (1 in 1/share, rounded)?"""
    return int(np.floor((index + 1) * share + 0.5)) > int(np.floor(index * share + 0.5))


def street_location(seed: int, street_key: str, singapore_share: float) -> str:
    u = stable_seed(seed, "nuscenes", street_key, "location") / 0x7FFFFFFF
    if u < singapore_share:
        return SINGAPORE[int(u / max(singapore_share, 1e-9) * len(SINGAPORE)) % len(SINGAPORE)]
    return "boston-seaport"


def plan_nuscenes(cfg: SynthConfig, profile: SynthProfile, seed: int) -> NuScenesPlan:
    ns = profile.nuscenes
    duration = (ns.keyframes_per_scene - 1) / nf.KEYFRAME_HZ + _LEAD_SWEEPS / ns.camera_hz
    length = _X_START + (duration + 2.0) * cfg.drive.speed_mps[1]
    streets: dict[str, Street] = {}
    worlds: dict[str, World] = {}
    drives: dict[str, Drive] = {}
    scenes: list[ScenePlanEntry] = []
    for s_index, split in enumerate(nf.SPLITS):
        per_condition = ns.scenes_per_condition.get(split, 0)
        names = nf.official_scene_names(split, per_condition * len(nf.CONDITIONS))
        for c_index, condition in enumerate(nf.CONDITIONS):
            for i in range(per_condition):
                scene_key = f"{split}-{condition}-{i}"
                # Val scenes of the same index share the street (paired across conditions).
                street_key = f"{split}-{i}" if split == "val" else scene_key
                if street_key not in streets:
                    streets[street_key] = build_street(
                        cfg.world, stable_seed(seed, "nuscenes", street_key, "world"), (0.0, length + 40.0)
                    )
                street = streets[street_key]
                location = street_location(seed, street_key, ns.singapore_share)
                side, vehicle, utc = LOCATIONS[location]
                rng = np.random.default_rng(stable_seed(seed, "nuscenes", scene_key, "drive"))
                drive = Drive(street.road, drive_spec(cfg.drive, rng, _X_START, -1.0, duration + 1.0, side))
                rainy = condition == "night" and evenly_chosen(i, ns.night_rain_share)
                render_condition = "night-rain" if rainy else condition
                name = names[c_index * per_condition + i]
                hour = START_HOUR[condition]
                start_us = _EPOCH_US + (hour * 3600 + 97 * (c_index * per_condition + i)) * 1_000_000
                cam, lidar = nf.plan_timestamps(
                    start_us, ns.keyframes_per_scene, camera_hz=ns.camera_hz, lidar_offset_us=-ns.camera_offset_us
                )
                lead = tuple(int(start_us - round(k * 1e6 / ns.camera_hz)) for k in range(_LEAD_SWEEPS, 0, -1))
                spec = nf.SceneSpec(
                    name=name,
                    description=DESCRIPTIONS[render_condition],
                    location=location,
                    log_name=f"{vehicle}-2018-07-31-{hour:02d}-{s_index:02d}-{i:02d}{utc}",
                    date_captured="2018-07-31",
                    split=split,
                    condition=condition,
                    camera_timestamps_us=lead + cam,
                    lidar_timestamps_us=lidar,
                    vehicle=vehicle,
                    metadata={"drive_id": scene_key, "street": street_key, "world_seed": street.seed,
                              "paired_street": split == "val", "render_condition": render_condition,
                              "traffic_side": "left" if side > 0 else "right"},
                )
                traffic = build_traffic(cfg.world.traffic, street, stable_seed(seed, "nuscenes", scene_key, "traffic"),
                                        drive, side)
                worlds[name], drives[name] = World(street, traffic), drive
                scenes.append(ScenePlanEntry(spec, street_key, drive.spec, start_us, render_condition))
    return NuScenesPlan(streets, worlds, drives, tuple(scenes), profile, seed)


def recorded_pose(t_global_ego: np.ndarray) -> np.ndarray:
    """The ego pose as nuScenes records it: the true pose with z = 0 (the map frame has no height)."""
    out = t_global_ego.copy()
    out[2, 3] = 0.0
    return out


def render_camera(plan: NuScenesPlan, entry: ScenePlanEntry, t_us: int, condition: str | None = None):
    """(RGB float (900,1600,3), depth (900,1600), recorded T_global_ego) of the CAM_FRONT frame at ``t_us``;
    ``condition`` renders the same frame under another render condition (paired renders); ``None`` = the
    scene's own (``entry.render_condition``)."""
    drive = plan.drive(entry)
    tau = (t_us - entry.start_us) / 1e6
    t_global_ego = drive.ego_pose(tau)
    spec = entry.spec
    r = render_view(
        plan.world_of(entry).scene_at(tau),
        spec.camera_intrinsic,
        t_global_ego @ spec.T_ego_cam,
        nf.IMAGE_WIDTH,
        nf.IMAGE_HEIGHT,
        condition or entry.render_condition,
        stable_seed(plan.seed, spec.name, t_us),
        t_global_ego,
        plan.profile.render_scale,
        pose_at=lambda dt_s: drive.ego_pose(tau + dt_s) @ spec.T_ego_cam,
        lens_seed=stable_seed(plan.seed, spec.name, "lens"),
        time_s=tau,
        config=plan.profile.render,
        frame_hz=plan.profile.nuscenes.camera_hz,
    )
    return r.rgb, r.depth, recorded_pose(t_global_ego)


def write_scene(root: Path, plan: NuScenesPlan, scene_index: int) -> int:
    """Render and write one scene (all CAM_FRONT frames and LIDAR_TOP keyframes); returns frame count."""
    entry = plan.scenes[scene_index]
    spec = entry.spec
    world = plan.world_of(entry)
    drive = plan.drive(entry)
    writer = nf.NuScenesWriter(root)
    writer.add_scene(spec)
    for t_us in spec.camera_timestamps_us:
        rgb, depth, t_global_ego = render_camera(plan, entry, t_us)
        writer.write_camera_frame(
            spec.name, nf.CameraFrame(t_us, t_global_ego, np.round(rgb * 255).astype(np.uint8), depth)
        )
    dirs, ring = nf.hdl32e_beam_directions(plan.profile.nuscenes.lidar_azimuth_steps)
    for t_us in spec.lidar_timestamps_us:
        tau = (t_us - entry.start_us) / 1e6
        t_global_ego = drive.ego_pose(tau)
        t_global_lidar = t_global_ego @ spec.T_ego_lidar
        rng, refl = cast_lidar(
            world.scene_at(tau),
            t_global_lidar[:3, 3],
            dirs @ t_global_lidar[:3, :3].T,
            plan.profile.nuscenes.lidar_max_range_m,
        )
        ok = np.isfinite(rng)
        points = np.concatenate([dirs[ok] * rng[ok, None], 255.0 * refl[ok, None], ring[ok, None]], 1)
        writer.write_lidar_frame(spec.name, nf.LidarFrame(t_us, recorded_pose(t_global_ego),
                                                          points.astype(np.float32)))
    writer.end_scene(spec.name)
    return len(spec.camera_timestamps_us)


def finalize(root: Path, plan: NuScenesPlan) -> dict[str, int]:
    return nf.NuScenesWriter(root).finalize(expected_scenes=[e.spec.name for e in plan.scenes])
