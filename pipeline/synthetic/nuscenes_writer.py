"""Render the synthetic nuScenes scenes and write them through :mod:`nuscenes_format`.

Train scenes: every condition, each scene its own street and drive.  Val scenes: for each val drive,
a day-clear, a night and a day-rain scene re-drive the same street with identical poses at identical
scene times, so a day/night/rain gap measured on val is purely one of appearance.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.config import SynthConfig, SynthProfile
from pipeline.synthetic import nuscenes_format as nf
from pipeline.synthetic.lidar import cast_lidar
from pipeline.synthetic.render import render_view
from pipeline.synthetic.trajectory import Drive, DriveSpec, drive_spec
from pipeline.synthetic.world import World, build_world
from pipeline.utils.hashing import stable_seed

LOCATION = "boston-seaport"  # right-hand traffic, like the synthetic street
DESCRIPTIONS = {
    "day-clear": "Synthetic street, parked cars, oncoming traffic, trees",
    "night": "Night, synthetic street, street lamps, oncoming traffic",
    "day-rain": "Rain, synthetic street, wet road, oncoming traffic",
}
START_HOUR = {"day-clear": 11, "night": 20, "day-rain": 14}
_EPOCH_US = 1_533_000_000 * 1_000_000  # 2018-07-31, within the nuScenes collection period
_LEAD_SWEEPS = 1  # camera sweeps before the first keyframe, so it has a previous frame


@dataclass(frozen=True)
class ScenePlanEntry:
    spec: nf.SceneSpec
    world_key: str
    drive: DriveSpec
    start_us: int  # timestamp of scene time tau = 0


@dataclass(frozen=True)
class NuScenesPlan:
    worlds: dict[str, World]
    scenes: tuple[ScenePlanEntry, ...]
    profile: SynthProfile
    seed: int


def plan_nuscenes(cfg: SynthConfig, profile: SynthProfile, seed: int) -> NuScenesPlan:
    ns = profile.nuscenes
    duration = (ns.keyframes_per_scene - 1) / nf.KEYFRAME_HZ + _LEAD_SWEEPS / ns.camera_hz
    length = (duration + 2.0) * cfg.drive.speed_mps[1]
    worlds: dict[str, World] = {}
    scenes: list[ScenePlanEntry] = []
    for s_index, split in enumerate(nf.SPLITS):
        per_condition = ns.scenes_per_condition.get(split, 0)
        names = nf.official_scene_names(split, per_condition * len(nf.CONDITIONS))
        for c_index, condition in enumerate(nf.CONDITIONS):
            for i in range(per_condition):
                # Val scenes of the same index share world and drive (paired across conditions).
                drive_id = f"{split}-{i}" if split == "val" else f"{split}-{condition}-{i}"
                if drive_id not in worlds:
                    worlds[drive_id] = build_world(
                        cfg.world, stable_seed(seed, "nuscenes", drive_id, "world"), (0.0, length + 40.0)
                    )
                rng = np.random.default_rng(stable_seed(seed, "nuscenes", drive_id, "drive"))
                drive = drive_spec(cfg.drive, rng, x_at_tau0=20.0, tau_start=-1.0, tau_end=duration + 1.0)
                name = names[c_index * per_condition + i]
                hour = START_HOUR[condition]
                start_us = _EPOCH_US + (hour * 3600 + 97 * (c_index * per_condition + i)) * 1_000_000
                cam, lidar = nf.plan_timestamps(
                    start_us, ns.keyframes_per_scene, camera_hz=ns.camera_hz, lidar_offset_us=-ns.camera_offset_us
                )
                lead = tuple(int(start_us - round(k * 1e6 / ns.camera_hz)) for k in range(_LEAD_SWEEPS, 0, -1))
                spec = nf.SceneSpec(
                    name=name,
                    description=DESCRIPTIONS[condition],
                    location=LOCATION,
                    log_name=f"n015-2018-07-31-{hour:02d}-{s_index:02d}-{i:02d}-0400",
                    date_captured="2018-07-31",
                    split=split,
                    condition=condition,
                    camera_timestamps_us=lead + cam,
                    lidar_timestamps_us=lidar,
                    metadata={"drive_id": drive_id, "world_seed": worlds[drive_id].seed, "paired": split == "val"},
                )
                scenes.append(ScenePlanEntry(spec, drive_id, drive, start_us))
    return NuScenesPlan(worlds, tuple(scenes), profile, seed)


def render_camera(plan: NuScenesPlan, entry: ScenePlanEntry, t_us: int, condition: str | None = None):
    """(RGB float (900,1600,3), depth (900,1600)) of the CAM_FRONT frame at ``t_us``; ``condition``
    renders the same frame under another render condition (paired renders); ``None`` = the scene's."""
    world = plan.worlds[entry.world_key]
    tau = (t_us - entry.start_us) / 1e6
    t_global_ego = Drive(world.road, entry.drive).ego_pose(tau)
    spec = entry.spec
    r = render_view(
        world.scene_at(tau),
        spec.camera_intrinsic,
        t_global_ego @ spec.T_ego_cam,
        nf.IMAGE_WIDTH,
        nf.IMAGE_HEIGHT,
        condition or spec.condition,
        stable_seed(plan.seed, spec.name, t_us),
        t_global_ego,
        plan.profile.render_scale,
    )
    return r.rgb, r.depth, t_global_ego


def write_scene(root: Path, plan: NuScenesPlan, scene_index: int) -> int:
    """Render and write one scene (all CAM_FRONT frames and LIDAR_TOP keyframes); returns frame count."""
    entry = plan.scenes[scene_index]
    spec = entry.spec
    world = plan.worlds[entry.world_key]
    drive = Drive(world.road, entry.drive)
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
        writer.write_lidar_frame(spec.name, nf.LidarFrame(t_us, t_global_ego, points.astype(np.float32)))
    writer.end_scene(spec.name)
    return len(spec.camera_timestamps_us)


def finalize(root: Path, plan: NuScenesPlan) -> dict[str, int]:
    return nf.NuScenesWriter(root).finalize(expected_scenes=[e.spec.name for e in plan.scenes])
