"""Render the synthetic RobotCar runs and write them in the real RobotCar raw layout.

Every run drives the same route (one street: buildings, lamps, trees), each with its own drive (speed
profile, lane wander, wobbles) and its own traffic (parked cars, moving vehicles, pedestrians, the
vehicle ahead), on the left as in Oxford.  Chunks 1..N-1 (training) are one continuous stretch near the
start of the route (run i starting ``i * RUN_STAGGER_M`` further along); the last chunk (test) is
``test_stretches`` stretches of the route, the same street stretches for every run, separated by at least
``test_stretch_gap_m`` of unrendered driving (stereo timestamps jump there), each with laser scans
``lidar_margin_s`` before and after its frames.  So the night test frames look at the day test frames'
streets from other poses, with other cars.

Layout written under ``<out>/robotcar/`` (docs/reference/raw_formats.md Part A):
``<run>/stereo/left/<t>.png`` (8-bit GBRG mosaics, distorted), ``<run>/stereo.timestamps``,
``<run>/lms_front/<t>.bin``, ``<run>/lms_front.timestamps``, ``<run>/gps/ins.csv``, ``<run>/vo/vo.csv``,
``models/stereo_wide_left.txt`` + LUT, ``extrinsics/{stereo,lms_front,ins}.txt``; ground truth beside
it: ``<run>/synthetic_gt/depth/<t>.png`` (undistorted 1280x960, 16-bit PNG of ``round(depth * 256)``, 0 = sky;
:mod:`pipeline.data.depth_png`) and ``<run>/synthetic_gt/poses.csv``.  INS and VO cover the whole run.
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
from pipeline.synthetic.street import build_street
from pipeline.synthetic.traffic import build_traffic
from pipeline.synthetic.trajectory import Drive, DriveSpec, drive_spec
from pipeline.synthetic.world import Street, World
from pipeline.utils.hashing import stable_seed

RUN_CONDITIONS = {"day": "day-clear", "night": "night"}
TRAFFIC_SIDE = 1  # Oxford: left-hand traffic
LMS_MAX_RANGE_M = 50.0  # LMS-151 range
LMS_DECIMALS = 6
ROUTE_END_M = 40.0  # route built this far beyond the last laser scan's reach
RUN_STAGGER_M = 25.0  # run i starts its training stretch this many metres times i along the route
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
    t0_us: int  # timestamp of scene time tau = 0 (the first training frame)
    frame_us: np.ndarray  # stereo frame timestamps
    frame_chunk: np.ndarray
    frame_stretch: np.ndarray  # -1: the training stretch; k: test stretch k
    lidar_us: np.ndarray  # laser scans: around the training stretch and around every test stretch
    ins_us: np.ndarray  # the whole run
    vo_us: np.ndarray  # stereo VO times: the camera clock over the INS span (as real VO covers the run)

    def tau(self, t_us) -> np.ndarray:
        return (np.asarray(t_us, dtype=np.int64) - self.t0_us) / 1e6


@dataclass(frozen=True, eq=False)
class RobotCarPlan:
    street: Street
    worlds: dict[str, World]  # per run name: the street with that run's traffic
    drives: dict[str, Drive]
    runs: tuple[RunPlan, ...]
    camera_height: float
    profile: SynthProfile
    seed: int
    test_stretch_x: np.ndarray  # centre-line abscissa where each test stretch starts (shared by the runs)

    def drive(self, run: RunPlan) -> Drive:
        return self.drives[run.name]

    def world_of(self, run: RunPlan) -> World:
        return self.worlds[run.name]


def _split(total: int, parts: int) -> list[int]:
    """``total`` frames in ``parts`` near-equal stretches."""
    return [total // parts + (1 if k < total % parts else 0) for k in range(parts)]


def test_stretch_starts(cfg: SynthConfig, profile: SynthProfile) -> tuple[np.ndarray, list[int], float]:
    """(abscissa where each test stretch starts, frames per stretch, abscissa where the route ends).

    Stretches are placed for the fastest drive (``speed_mps[1]``), so in every run a stretch ends before
    the next gap begins and at least ``test_stretch_gap_m`` separate them (x distances never exceed arc
    lengths)."""
    rc = profile.robotcar
    v_max = cfg.drive.speed_mps[1]
    frame_dt = 1.0 / rc.camera_hz
    n_train = (rc.chunks - 1) * rc.frames_per_chunk
    sizes = _split(rc.frames_per_chunk if rc.test_frames is None else rc.test_frames, rc.test_stretches)
    x = (len(rc.runs) - 1) * RUN_STAGGER_M + (n_train * frame_dt + rc.stop_s) * v_max + rc.test_stretch_gap_m
    starts = []
    for n in sizes:
        starts.append(x)
        x += n * frame_dt * v_max + rc.test_stretch_gap_m
    route_end = starts[-1] + (sizes[-1] * frame_dt + rc.lidar_margin_s) * v_max + LMS_MAX_RANGE_M + ROUTE_END_M
    return np.asarray(starts), sizes, route_end


def _run_drive(cfg: SynthConfig, profile: SynthProfile, street: Street, seed: int, name: str, x_start: float,
               route_end: float):
    """The run's drive from ``x_start`` at tau = 0 until it passes ``route_end``."""
    rc = profile.robotcar
    frame_dt = 1.0 / rc.camera_hz
    rng = np.random.default_rng(stable_seed(seed, "robotcar", name, "drive"))
    stop_at = 1.5 * rc.frames_per_chunk * frame_dt if rc.stop_s > 0 else None
    lo = cfg.drive.speed_mps[0]
    tau_start = -(rc.lidar_margin_s + 1.5)
    generous = (float(street.road.arc(route_end)) - float(street.road.arc(x_start))) / lo + rc.stop_s + 10.0
    spec = drive_spec(cfg.drive, rng, x_start, tau_start, generous, TRAFFIC_SIDE, stop_at=stop_at,
                      stop_duration=rc.stop_s)
    tau_end = Drive(street.road, spec).tau_at_abscissa(route_end) + 1.0
    return Drive(street.road, dataclasses.replace(spec, tau_end=tau_end))


def _frame_ticks(drive: Drive, n_train: int, starts: np.ndarray, sizes: list[int], frame_dt: float):
    """Camera ticks (tau = tick * frame_dt) of the training frames and of each test stretch."""
    ticks = [np.arange(n_train)]
    stretch = [np.full(n_train, -1)]
    for k, (x, n) in enumerate(zip(starts, sizes)):
        first = int(np.ceil(drive.tau_at_abscissa(float(x)) / frame_dt))
        ticks.append(first + np.arange(n))
        stretch.append(np.full(n, k))
    return np.concatenate(ticks), np.concatenate(stretch)


def _windows(times_us: np.ndarray, groups: np.ndarray, margin_us: float) -> list[tuple[float, float]]:
    """``[first - margin, last + margin]`` of each group of frames."""
    return [(times_us[groups == g].min() - margin_us, times_us[groups == g].max() + margin_us)
            for g in np.unique(groups)]


def _in_windows(t: np.ndarray, windows) -> np.ndarray:
    return np.any([(t >= a) & (t <= b) for a, b in windows], axis=0)


def _plan_run(cfg, profile, plan_seed, street, index, key, starts, sizes, route_end):
    rc = profile.robotcar
    name = rc.runs[key]
    frame_dt = 1.0 / rc.camera_hz
    n_train = (rc.chunks - 1) * rc.frames_per_chunk
    drive = _run_drive(cfg, profile, street, plan_seed, name, index * RUN_STAGGER_M, route_end)
    ticks, stretch = _frame_ticks(drive, n_train, starts, sizes, frame_dt)
    t0_us = run_epoch_us(name) + int(round((rc.lidar_margin_s + 1.5) * 1e6))
    frame_us = t0_us + np.round(ticks * frame_dt * 1e6).astype(np.int64)
    chunk = np.where(stretch < 0, np.arange(len(ticks)) // rc.frames_per_chunk + 1, rc.chunks).astype(np.int64)
    margin_us = rc.lidar_margin_s * 1e6
    lidar_us = _regular_times(frame_us[0] - margin_us, frame_us[-1] + margin_us, rc.lidar_hz, offset_us=3_217)
    lidar_us = lidar_us[_in_windows(lidar_us, _windows(frame_us, stretch, margin_us))]
    ins_us = _regular_times(frame_us[0] - margin_us - 0.5e6, frame_us[-1] + margin_us + 0.5e6, rc.ins_hz,
                            offset_us=1_113)
    # VO runs at the camera clock (the frames' own timestamps included) over the INS span, so it
    # brackets every lms_front scan as real VO does, not just the rendered frames.
    k_vo = np.arange(int(np.ceil((ins_us[0] - t0_us) / 1e6 / frame_dt)), int(np.floor((ins_us[-1] - t0_us) / 1e6
                                                                                        / frame_dt)) + 1)
    vo_us = t0_us + np.round(k_vo * frame_dt * 1e6).astype(np.int64)
    vo_us = vo_us[(vo_us >= ins_us[0]) & (vo_us <= ins_us[-1])]
    traffic = build_traffic(cfg.world.traffic, street, stable_seed(plan_seed, "robotcar", name, "traffic"), drive,
                            TRAFFIC_SIDE)
    run = RunPlan(name, RUN_CONDITIONS[key], drive.spec, t0_us, frame_us, chunk, stretch, lidar_us, ins_us, vo_us)
    return run, drive, World(street, traffic)


def plan_robotcar(cfg: SynthConfig, profile: SynthProfile, seed: int) -> RobotCarPlan:
    starts, sizes, route_end = test_stretch_starts(cfg, profile)
    v_max = cfg.drive.speed_mps[1]
    back = (profile.robotcar.lidar_margin_s + 1.5) * v_max + LMS_MAX_RANGE_M
    street = build_street(cfg.world, stable_seed(seed, "robotcar", "world"), (-back, route_end))
    runs, drives, worlds = [], {}, {}
    for index, (key, name) in enumerate(profile.robotcar.runs.items()):
        if key not in RUN_CONDITIONS:
            raise ValueError(f"synth robotcar.runs: unknown run key {key!r}; expected {sorted(RUN_CONDITIONS)}")
        run, drives[name], worlds[name] = _plan_run(cfg, profile, seed, street, index, key, starts, sizes, route_end)
        runs.append(run)
    return RobotCarPlan(street, worlds, drives, tuple(runs), cfg.drive.camera_height_m, profile, seed, starts)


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


def vehicle_poses(plan: RobotCarPlan, run: RunPlan, t_us) -> np.ndarray:
    """``T_world_vehicle`` (N,4,4) at timestamps."""
    return plan.drive(run).ego_poses(run.tau(np.atleast_1d(t_us))) @ t_ego_vehicle(plan.camera_height)


def vehicle_pose(plan: RobotCarPlan, run: RunPlan, t_us: int) -> np.ndarray:
    """``T_world_vehicle`` at a timestamp."""
    return vehicle_poses(plan, run, [t_us])[0]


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
    g_ego_cam = t_ego_vehicle(plan.camera_height) @ rf.G_CAMERA_IMAGE_STEREO
    r = render_view(
        plan.world_of(run).scene_at(tau),
        k_canvas,
        t_world_ego @ g_ego_cam,
        rf.STEREO_WIDTH + 2 * m,
        rf.STEREO_HEIGHT + 2 * m,
        condition or run.condition,
        stable_seed(plan.seed, run.name, t_us),
        t_world_ego,
        plan.profile.render_scale,
        pose_at=lambda dt_s: drive.ego_pose(tau + dt_s) @ g_ego_cam,
        lens_seed=stable_seed(plan.seed, run.name, "lens"),
        time_s=tau,
        config=plan.profile.render,
        frame_hz=plan.profile.robotcar.camera_hz,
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
    n_beams = len(beams)
    total = 0
    world = plan.world_of(run)
    for start in range(0, len(run.lidar_us), scans_per_batch):
        times = run.lidar_us[start : start + scans_per_batch]
        taus = run.tau(times)
        poses = vehicle_poses(plan, run, times) @ g_vehicle_laser
        dirs = np.einsum("sij,bj->sbi", poses[:, :3, :3], beams).reshape(-1, 3)
        origins = np.repeat(poses[:, :3, 3], n_beams, axis=0)
        rng, refl = cast_lidar_timed(world, origins, dirs, np.repeat(taus, n_beams), LMS_MAX_RANGE_M)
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
    t_ned_ins = t_ned_world() @ vehicle_poses(plan, run, run.ins_us) @ g_vehicle_ins
    pos = t_ned_ins[:, :3, 3]
    vel = np.gradient(pos, run.ins_us / 1e6, axis=0)
    rf.write_ins(folder / "gps" / "ins.csv", run.ins_us, t_ned_ins, vel)
    rf.write_vo(folder / "vo" / "vo.csv", run.vo_us, vehicle_poses(plan, run, run.vo_us))
    cams = vehicle_poses(plan, run, run.frame_us) @ rf.G_CAMERA_IMAGE_STEREO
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
