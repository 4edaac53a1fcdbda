"""Paired renders: one frame of the synthetic world rendered under several conditions.

The public writer functions render any planned frame under any condition with the same geometry, pose
and traffic (:func:`robotcar_writer.render_frame`, :func:`nuscenes_writer.render_camera`). This module
picks the frames and renders them; :mod:`.paired_writer` processes them as the extraction does and writes
them for the translation score.

Frame choices (deterministic, evenly spaced):

* check frames (the realism figures of ``synth_check``): RobotCar: the day run's frames over the whole run,
  grouped by position (the first and second half of the route are the two folds of a fit); nuScenes: one
  scene per distinct street (the val streets are shared by the val scenes of every condition; each train
  scene has its own), grouped by street.
* score frames (the translation score): the day TEST frames: RobotCar: the day run's test chunk;
  nuScenes: the CAM_FRONT keyframes of the day-clear val scenes (the test targets).

A "noise twin" is a second render of a frame with another sensor-noise seed: the plan with another
``seed``, which (the world and the drives being built into the plan already) only seeds the per-frame
randomness of the render. :func:`render_pair` checks that the twin's depth is identical.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from pipeline.config import SOURCE_CONDITION
from pipeline.synthetic import nuscenes_format as nf
from pipeline.synthetic import nuscenes_writer, robotcar_writer
from pipeline.synthetic import robotcar_format as rf
from pipeline.synthetic.generate import Plans
from pipeline.synthetic.render import render_view
from pipeline.utils.hashing import stable_seed

DATASETS = ("robotcar", "nuscenes")


@dataclass(frozen=True)
class FrameRef:
    """A planned frame: run (RobotCar) or scene (nuScenes) index of the plan, its timestamp, and its group
    (frames of one group stay on one side of a fit / score split)."""

    dataset: str
    index: int
    t_us: int
    group: str

    @property
    def name(self) -> str:
        return f"{self.index}_{self.t_us}"


@dataclass(frozen=True)
class Rendered:
    rgb: np.ndarray  # float RGB in [0, 1] at native size (undistorted)
    depth: np.ndarray  # GT depth (m), 0 = sky
    mosaic: Optional[np.ndarray]  # RobotCar: the raw GBRG mosaic the writer stores


def _evenly(items: list, count: int) -> list:
    if len(items) <= count:
        return items
    return [items[i] for i in np.linspace(0, len(items) - 1, count).round().astype(int)]


def _day_run(plans: Plans) -> int:
    for i, run in enumerate(plans.robotcar.runs):
        if run.condition == SOURCE_CONDITION:
            return i
    raise ValueError(f"synthetic RobotCar plan: no {SOURCE_CONDITION} run")


def robotcar_check_frames(plans: Plans, count: int) -> list[FrameRef]:
    """``count`` day-run frames evenly spaced over the run; group = the frame's order along the route."""
    r = _day_run(plans)
    ts = [int(t) for t in plans.robotcar.runs[r].frame_us]
    return [FrameRef("robotcar", r, t, f"{k:06d}") for k, t in enumerate(_evenly(ts, count))]


def street_scenes(plans: Plans) -> list[int]:
    """One scene index per distinct street (world): its day-clear scene where there is one, else the first."""
    scenes = plans.nuscenes.scenes
    by_street: dict[str, list[int]] = {}
    for i, e in enumerate(scenes):
        by_street.setdefault(e.world_key, []).append(i)
    return [min(idx, key=lambda i: (scenes[i].spec.condition != SOURCE_CONDITION, i))
            for _, idx in sorted(by_street.items())]


def nuscenes_check_frames(plans: Plans, count: int) -> list[FrameRef]:
    """``count`` CAM_FRONT frames evenly spaced over one scene per street; group = the street."""
    refs = [
        FrameRef("nuscenes", i, int(t), plans.nuscenes.scenes[i].world_key)
        for i in street_scenes(plans)
        for t in plans.nuscenes.scenes[i].spec.camera_timestamps_us
    ]
    return _evenly(refs, count)


def robotcar_score_frames(plans: Plans, count: int) -> list[FrameRef]:
    """``count`` frames evenly spaced over the day run's test (last) chunk."""
    r = _day_run(plans)
    run = plans.robotcar.runs[r]
    test = [int(t) for t, c in zip(run.frame_us, run.frame_chunk) if c == run.frame_chunk.max()]
    return [FrameRef("robotcar", r, t, "test") for t in _evenly(test, count)]


def nuscenes_score_frames(plans: Plans, count: int) -> list[FrameRef]:
    """``count`` CAM_FRONT keyframes (the test targets) evenly spaced over the day-clear val scenes."""
    refs = []
    for i, e in enumerate(plans.nuscenes.scenes):
        if e.spec.split == "val" and e.spec.condition == SOURCE_CONDITION:
            keyframes = nf.make_scene_plan(e.spec).camera_keyframe_index
            refs += [FrameRef("nuscenes", i, int(e.spec.camera_timestamps_us[k]), e.world_key) for k in keyframes]
    return _evenly(refs, count)


def dataset_conditions(plans: Plans, dataset: str) -> list[str]:
    """The conditions a dataset's raw tree holds (day-clear first)."""
    if dataset == "robotcar":
        conds = {run.condition for run in plans.robotcar.runs}
    else:
        conds = {e.spec.condition for e in plans.nuscenes.scenes}
    return sorted(conds, key=lambda c: (c != SOURCE_CONDITION, c))


def noise_twin(plans: Plans) -> Plans:
    """The same plans with another seed for the per-frame randomness of the renders (sensor noise)."""
    return Plans(
        dataclasses.replace(plans.robotcar, seed=stable_seed(plans.robotcar.seed, "noise-twin")),
        dataclasses.replace(plans.nuscenes, seed=stable_seed(plans.nuscenes.seed, "noise-twin")),
    )


def render(plans: Plans, ref: FrameRef, condition: str, maps=None) -> Rendered:
    """Render ``ref`` under ``condition`` (``maps``: RobotCar distortion maps, built when not given)."""
    if ref.dataset == "robotcar":
        plan = plans.robotcar
        maps = maps or robotcar_writer.distortion_maps(plan.profile)
        rgb, depth, mosaic = robotcar_writer.render_frame(plan, plan.runs[ref.index], ref.t_us, maps, condition)
        return Rendered(rgb, depth, mosaic)
    plan = plans.nuscenes
    rgb, depth, _ = nuscenes_writer.render_camera(plan, plan.scenes[ref.index], ref.t_us, condition)
    return Rendered(rgb, depth, None)


def render_pair(plans: Plans, twin: Plans, ref: FrameRef, condition: str, maps=None) -> tuple[Rendered, Rendered]:
    """``ref`` under ``condition`` rendered with the plans' noise seed and with the twin's."""
    a, b = render(plans, ref, condition, maps), render(twin, ref, condition, maps)
    if not np.array_equal(a.depth, b.depth):
        raise RuntimeError(f"{ref}: the noise twin changed the GT depth: the plan seed feeds more than noise")
    return a, b


def render_diagnostics(plans: Plans, ref: FrameRef, condition: str):
    """The renderer's :class:`~pipeline.synthetic.render.Render` of ``ref`` under ``condition`` with its
    per-pixel decomposition (``render_view(..., diagnostics=True)``, effects off): ``.aux`` and the GT
    ``.depth``.

    The camera is the writers' (pose, intrinsics, image size, render scale and quality config, frame rate),
    without RobotCar's lens-distortion margin: the figures read fractions of pixels, not images."""
    if ref.dataset == "robotcar":
        plan = plans.robotcar
        run = plan.runs[ref.index]
        tau = float(run.tau(ref.t_us))
        scene, t_world_ego = plan.world_of(run).scene_at(tau), plan.drive(run).ego_pose(tau)
        k, t_world_cam = robotcar_writer.camera_intrinsics(), robotcar_writer.camera_pose(plan, run, ref.t_us)
        size, hz = (rf.STEREO_WIDTH, rf.STEREO_HEIGHT), plan.profile.robotcar.camera_hz
    else:
        plan = plans.nuscenes
        entry = plan.scenes[ref.index]
        tau = (ref.t_us - entry.start_us) / 1e6
        scene, t_world_ego = plan.world_of(entry).scene_at(tau), plan.drive(entry).ego_pose(tau)
        k, t_world_cam = entry.spec.camera_intrinsic, t_world_ego @ entry.spec.T_ego_cam
        size, hz = (nf.IMAGE_WIDTH, nf.IMAGE_HEIGHT), plan.profile.nuscenes.camera_hz
    return render_view(scene, k, t_world_cam, *size, condition, 0, t_world_ego, plan.profile.render_scale,
                       effects=False, config=plan.profile.render, frame_hz=hz, diagnostics=True)


def resized_mask(depth: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``depth > 0`` resampled (nearest) to the shape of ``like`` (a render-resolution buffer)."""
    h, w = like.shape[:2]
    return cv2.resize(depth, (w, h), interpolation=cv2.INTER_NEAREST) > 0
