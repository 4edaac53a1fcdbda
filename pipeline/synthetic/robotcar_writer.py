"""Render the synthetic RobotCar runs and write them in the real RobotCar raw layout.

Each run drives the same street; chunks 1-5 (training) differ between runs (another speed history,
so other poses), and the last chunk (test) of every run re-drives identical poses at identical scene
times, so the night test chunk is the day test chunk at another time of day (formats.md C1;
datasets.md 1.1).

Layout written under ``<out>/robotcar/`` (formats.md Part A):
``<run>/stereo/left/<t>.png`` (8-bit GBRG mosaics, distorted), ``<run>/stereo.timestamps``,
``<run>/lms_front/<t>.bin``, ``<run>/lms_front.timestamps``, ``<run>/gps/ins.csv``, ``<run>/vo/vo.csv``,
``models/stereo_wide_left.txt`` + LUT, ``extrinsics/{stereo,lms_front,ins}.txt``; ground truth beside
it: ``<run>/synthetic_gt/depth/<t>.png`` (undistorted 1280x960, 16-bit PNG of ``round(depth * 256)``, 0 = sky;
:mod:`pipeline.data.depth_png`) and ``<run>/synthetic_gt/poses.csv``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.config import SynthConfig, SynthProfile
from pipeline.data.depth_png import DENSE_DEPTH_PNG_PARAMS, encode_depth_png
from pipeline.geometry.transforms import se3_from_xyzrpy
from pipeline.synthetic import robotcar_format as rf
from pipeline.synthetic.lidar import cast_lidar_timed
from pipeline.synthetic.render import render_view
from pipeline.synthetic.trajectory import Drive, DriveSpec, drive_spec
from pipeline.synthetic.world import World, build_world
from pipeline.utils.hashing import stable_seed

RUN_CONDITIONS = {"day": "day-clear", "night": "night"}
LMS_MAX_RANGE_M = 50.0  # LMS-151 range
# Before the shared test chunk, run i drives this much faster (even i) or slower (odd i), so the
# training chunks of the runs cover other stretches of the street (other drives, not other views).
HISTORY_SPEED_OFFSET_MPS = 3.0
LMS_DECIMALS = 6
# Vehicle (= stereo camera) frame x forward, y right, z down, at the camera; ego frame x forward,
# y left, z up on the ground below it.
_R_EGO_VEHICLE = np.diag([1.0, -1.0, -1.0])
# World (x east, y north, z up) -> INS navigation frame (north, east, down), plus a UTM offset.
_R_NED_WORLD = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_UTM_ORIGIN = (5_735_800.0, 620_100.0, -60.0)  # northing, easting, down of the world origin (Oxford, 30U)


def t_ego_vehicle(camera_height: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _R_EGO_VEHICLE
    t[2, 3] = camera_height
    return t


def t_ned_world() -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _R_NED_WORLD
    t[:3, 3] = _UTM_ORIGIN
    return t


def run_epoch_us(run_name: str) -> int:
    """UNIX microseconds of a run folder name ``YYYY-MM-DD-HH-MM-SS`` (UTC, as the folders are)."""
    t = dt.datetime.strptime(run_name, "%Y-%m-%d-%H-%M-%S").replace(tzinfo=dt.timezone.utc)
    return int(t.timestamp()) * 1_000_000


@dataclass(frozen=True)
class RunPlan:
    name: str
    condition: str
    drive: DriveSpec
    t0_us: int  # timestamp of scene time tau = 0
    frame_us: np.ndarray  # stereo frame timestamps
    frame_chunk: np.ndarray
    lidar_us: np.ndarray
    ins_us: np.ndarray
    vo_us: np.ndarray  # stereo VO times: the camera clock over the whole INS span (as real VO covers the run)

    def tau(self, t_us) -> np.ndarray:
        return (np.asarray(t_us, dtype=np.int64) - self.t0_us) / 1e6


@dataclass(frozen=True)
class RobotCarPlan:
    world: World
    runs: tuple[RunPlan, ...]
    camera_height: float
    profile: SynthProfile
    seed: int

    def drive(self, run: RunPlan) -> Drive:
        return Drive(self.world.road, run.drive)


def plan_robotcar(cfg: SynthConfig, profile: SynthProfile, seed: int) -> RobotCarPlan:
    rc = profile.robotcar
    frame_dt = 1.0 / rc.camera_hz
    n_train = (rc.chunks - 1) * rc.frames_per_chunk
    n_test = rc.frames_per_chunk if rc.test_frames is None else rc.test_frames
    tau_first = -n_train * frame_dt
    tau_last = (n_test - 1) * frame_dt
    v_max = cfg.drive.speed_mps[1]
    history = (tau_last - tau_first + 2 * rc.lidar_margin_s) * v_max + 40.0
    x_test = history  # centre-line abscissa where the test chunk starts (tau = 0)
    world = build_world(
        cfg.world,
        stable_seed(seed, "robotcar", "world"),
        (0.0, x_test + (n_test * frame_dt + rc.lidar_margin_s) * v_max + 40.0),
    )
    rng = np.random.default_rng(stable_seed(seed, "robotcar", "drive"))
    # One drive shared by all runs (phases drawn once), so every run's test chunk has the same poses.
    shared = drive_spec(
        cfg.drive,
        rng,
        x_at_tau0=x_test,
        tau_start=tau_first - rc.lidar_margin_s - 1.0,
        tau_end=tau_last + rc.lidar_margin_s + 1.0,
    )
    runs = []
    for i, (key, name) in enumerate(rc.runs.items()):
        if key not in RUN_CONDITIONS:
            raise ValueError(f"synth robotcar.runs: unknown run key {key!r}; expected {sorted(RUN_CONDITIONS)}")
        # Training chunks: a run-specific speed history before the shared test chunk.
        stop_at = tau_first + 1.5 * rc.frames_per_chunk * frame_dt if rc.stop_s > 0 else None
        spec = dataclasses.replace(
            shared,
            history_offset=HISTORY_SPEED_OFFSET_MPS * (-1) ** i,
            history_amplitude=3.0,
            history_phase=float(rng.uniform(0, 2 * np.pi)) + i,
            stop_at=stop_at,
            stop_duration=rc.stop_s,
        )
        epoch = run_epoch_us(name)
        t0_us = epoch + int(round((rc.lidar_margin_s + 1.0 - tau_first) * 1e6))
        k = np.arange(n_train + n_test)
        frame_us = t0_us + np.round((tau_first + k * frame_dt) * 1e6).astype(np.int64)
        chunk = np.where(k < n_train, k // rc.frames_per_chunk + 1, rc.chunks).astype(np.int64)
        lidar_us = _regular_times(
            frame_us[0] - rc.lidar_margin_s * 1e6, frame_us[-1] + rc.lidar_margin_s * 1e6, rc.lidar_hz, offset_us=3_217
        )
        ins_us = _regular_times(
            frame_us[0] - (rc.lidar_margin_s + 0.5) * 1e6,
            frame_us[-1] + (rc.lidar_margin_s + 0.5) * 1e6,
            rc.ins_hz,
            offset_us=1_113,
        )
        # VO runs at the camera clock (the frames' own timestamps included) over the INS span, so it
        # brackets every lms_front scan as real VO does, not just the rendered frames.
        k_vo = np.arange(
            int(np.ceil(((ins_us[0] - t0_us) / 1e6 - tau_first) / frame_dt)),
            int(np.floor(((ins_us[-1] - t0_us) / 1e6 - tau_first) / frame_dt)) + 1,
        )
        vo_us = t0_us + np.round((tau_first + k_vo * frame_dt) * 1e6).astype(np.int64)
        vo_us = vo_us[(vo_us >= ins_us[0]) & (vo_us <= ins_us[-1])]
        runs.append(RunPlan(name, RUN_CONDITIONS[key], spec, t0_us, frame_us, chunk, lidar_us, ins_us, vo_us))
    return RobotCarPlan(world, tuple(runs), cfg.drive.camera_height_m, profile, seed)


def _regular_times(start_us: float, end_us: float, hz: float, offset_us: int) -> np.ndarray:
    step = 1e6 / hz
    n = int(np.floor((end_us - start_us) / step)) + 1
    return (int(start_us) + offset_us + np.round(np.arange(n) * step)).astype(np.int64)


def camera_intrinsics() -> np.ndarray:
    return np.array(
        [
            [rf.STEREO_WIDE_LEFT_FX, 0, rf.STEREO_WIDE_LEFT_CX],
            [0, rf.STEREO_WIDE_LEFT_FY, rf.STEREO_WIDE_LEFT_CY],
            [0, 0, 1.0],
        ]
    )


def vehicle_pose(plan: RobotCarPlan, run: RunPlan, t_us: int) -> np.ndarray:
    """``T_world_vehicle`` at a timestamp."""
    return plan.drive(run).ego_pose(float(run.tau(t_us))) @ t_ego_vehicle(plan.camera_height)


def camera_pose(plan: RobotCarPlan, run: RunPlan, t_us: int) -> np.ndarray:
    """``T_world_camera`` (camera axes x right, y down, z forward) of ``stereo/left``."""
    return vehicle_pose(plan, run, t_us) @ rf.G_CAMERA_IMAGE_STEREO


def _lens(profile: SynthProfile) -> tuple:
    """(width, height, fx, fy, cx, cy, k1, k2) of the synthetic stereo/left lens."""
    rc = profile.robotcar
    return (
        rf.STEREO_WIDTH,
        rf.STEREO_HEIGHT,
        rf.STEREO_WIDE_LEFT_FX,
        rf.STEREO_WIDE_LEFT_FY,
        rf.STEREO_WIDE_LEFT_CX,
        rf.STEREO_WIDE_LEFT_CY,
        rc.distortion_k1,
        rc.distortion_k2,
    )


def distortion_maps(profile: SynthProfile) -> rf.InverseDistortionMaps:
    lens = _lens(profile)
    return rf.inverse_distortion_maps(*lens, margin=rf.required_margin(*lens) + 2)


def render_frame(
    plan: RobotCarPlan, run: RunPlan, t_us: int, maps: rf.InverseDistortionMaps, condition: str | None = None
):
    """Render one stereo/left frame: (undistorted RGB float, GT depth, raw GBRG mosaic).

    ``condition`` renders the same frame (geometry, pose, traffic) under another condition than the
    run's own (paired renders for the realism figures); ``None`` = the run's condition."""
    m = maps.margin
    k = camera_intrinsics()
    k_canvas = k.copy()
    k_canvas[0, 2] += m
    k_canvas[1, 2] += m
    tau = float(run.tau(t_us))
    drive = plan.drive(run)
    t_world_ego = drive.ego_pose(tau)
    t_world_cam = t_world_ego @ t_ego_vehicle(plan.camera_height) @ rf.G_CAMERA_IMAGE_STEREO
    r = render_view(
        plan.world.scene_at(tau),
        k_canvas,
        t_world_cam,
        rf.STEREO_WIDTH + 2 * m,
        rf.STEREO_HEIGHT + 2 * m,
        condition or run.condition,
        stable_seed(plan.seed, run.name, t_us),
        t_world_ego,
        plan.profile.render_scale,
    )
    canvas = np.round(r.rgb * 255.0).astype(np.uint8)
    raw = rf.mosaic_gbrg(rf.distort_canvas(canvas, maps))
    return r.rgb[m:-m, m:-m], r.depth[m:-m, m:-m], raw


def write_frame(
    out: Path, plan: RobotCarPlan, run_index: int, frame_index: int, maps: rf.InverseDistortionMaps
) -> None:
    run = plan.runs[run_index]
    t_us = int(run.frame_us[frame_index])
    _, depth, raw = render_frame(plan, run, t_us, maps)
    rf.write_stereo_png(out / run.name / "stereo" / "left" / f"{t_us}.png", raw)
    gt = out / run.name / "synthetic_gt" / "depth" / f"{t_us}.png"
    gt.parent.mkdir(parents=True, exist_ok=True)
    gt.write_bytes(encode_depth_png(depth, DENSE_DEPTH_PNG_PARAMS))


def write_lidar(out: Path, plan: RobotCarPlan, run_index: int, scans_per_batch: int = 50) -> int:
    """Ray-cast every lms_front scan of a run from the real extrinsic; returns the point count.

    Scans are cast in batches (one ray set of many scans, each ray at its own scan time and pose)."""
    run = plan.runs[run_index]
    g_vehicle_laser = se3_from_xyzrpy(*rf.EXTRINSICS_LMS_FRONT)
    beams = rf.lms151_beam_directions()
    angles = np.arctan2(beams[:, 1], beams[:, 0])
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    drive = plan.drive(run)
    n_beams = len(beams)
    total = 0
    for start in range(0, len(run.lidar_us), scans_per_batch):
        times = run.lidar_us[start : start + scans_per_batch]
        taus = run.tau(times)
        poses = np.stack([drive.ego_pose(float(t)) @ t_ego_vehicle(plan.camera_height) @ g_vehicle_laser for t in taus])
        dirs = np.einsum("sij,bj->sbi", poses[:, :3, :3], beams).reshape(-1, 3)
        origins = np.repeat(poses[:, :3, 3], n_beams, axis=0)
        rng, refl = cast_lidar_timed(plan.world, origins, dirs, np.repeat(taus, n_beams), LMS_MAX_RANGE_M)
        rng, refl = rng.reshape(len(times), n_beams), refl.reshape(len(times), n_beams)
        for i, t_us in enumerate(times):
            ok = np.isfinite(rng[i])
            pts = np.stack([rng[i, ok] * cos_a[ok], rng[i, ok] * sin_a[ok], refl[i, ok]], -1)
            # Round to 1 um (the sensor resolves mm): numpy's SIMD transcendental kernels can differ
            # in the last bit between processes, and files must be byte-identical for any worker count.
            pts = np.round(pts, LMS_DECIMALS)
            if len(pts) == 0:  # an empty scan is not representable; real scans always see the road
                pts = np.array([[LMS_MAX_RANGE_M, 0.0, 0.0]])
            rf.write_lms_scan(out / run.name / "lms_front" / f"{int(t_us)}.bin", pts)
            total += len(pts)
    return total


def write_run_metadata(out: Path, plan: RobotCarPlan, run_index: int) -> None:
    """Timestamps files, INS, VO and the ground-truth camera poses of one run."""
    run = plan.runs[run_index]
    folder = out / run.name
    rf.write_timestamps(folder / "stereo.timestamps", run.frame_us, run.frame_chunk)
    rf.write_timestamps(folder / "lms_front.timestamps", run.lidar_us, _chunk_of(run, run.lidar_us))
    g_vehicle_ins = se3_from_xyzrpy(*rf.EXTRINSICS_INS)
    ned = t_ned_world()
    t_ned_ins = np.stack([ned @ vehicle_pose(plan, run, int(t)) @ g_vehicle_ins for t in run.ins_us])
    pos = t_ned_ins[:, :3, 3]
    vel = np.gradient(pos, run.ins_us / 1e6, axis=0)
    rf.write_ins(folder / "gps" / "ins.csv", run.ins_us, t_ned_ins, vel)
    rf.write_vo(folder / "vo" / "vo.csv", run.vo_us, np.stack([vehicle_pose(plan, run, int(t)) for t in run.vo_us]))
    vehicle = np.stack([vehicle_pose(plan, run, int(t)) for t in run.frame_us])
    cams = vehicle @ rf.G_CAMERA_IMAGE_STEREO
    lines = ["timestamp," + ",".join(f"m{r}{c}" for r in range(4) for c in range(4))]
    lines += [f"{int(t)}," + ",".join(repr(float(v)) for v in m.ravel()) for t, m in zip(run.frame_us, cams)]
    path = folder / "synthetic_gt" / "poses.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def _chunk_of(run: RunPlan, t_us: np.ndarray) -> np.ndarray:
    """Chunk of a sensor time: the chunk of the nearest earlier stereo frame (same windows for all sensors)."""
    idx = np.clip(np.searchsorted(run.frame_us, t_us, side="right") - 1, 0, len(run.frame_us) - 1)
    return run.frame_chunk[idx]


def write_static_files(out: Path, profile: SynthProfile) -> None:
    models = out / "models"
    rf.write_camera_model(
        models,
        rf.STEREO_WIDE_LEFT_NAME,
        rf.STEREO_WIDE_LEFT_FX,
        rf.STEREO_WIDE_LEFT_FY,
        rf.STEREO_WIDE_LEFT_CX,
        rf.STEREO_WIDE_LEFT_CY,
    )
    u, v = rf.radial_distortion_lut(*_lens(profile))
    rf.write_distortion_lut(models / f"{rf.STEREO_WIDE_LEFT_NAME}_distortion_lut.bin", u, v)
    for name, values in (
        ("stereo", rf.EXTRINSICS_STEREO),
        ("lms_front", rf.EXTRINSICS_LMS_FRONT),
        ("ins", rf.EXTRINSICS_INS),
    ):
        rf.write_extrinsics(out / "extrinsics" / f"{name}.txt", *values)
