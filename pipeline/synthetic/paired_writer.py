"""Paired renders processed exactly as the extraction processes raw frames, written for the translation score.

A translator sees a paired render (:mod:`.paired`) as it sees a real input:

* RobotCar: the raw GBRG mosaic the writer would store -> :func:`pipeline.data.robotcar.image_processing.process_mosaic`
  (demosaic, LUT undistortion from the tree's camera model, the setting's crop and resize) -> the
  extractor's PNG;
* nuScenes: the 8-bit image -> the writer's JPEG (:func:`nuscenes_format.encode_jpeg`) -> decoded ->
  :func:`pipeline.data.nuscenes.extract.encode_image` (resize, JPEG quality 95) -> the extractor's JPEG.

Layout: :mod:`pipeline.data.paired_renders`.
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from pipeline.config import CropSetting
from pipeline.data import paired_renders
from pipeline.data.nuscenes import extract as ns_extract
from pipeline.data.robotcar import image_processing as rc_images
from pipeline.data.robotcar import raw as rc_raw
from pipeline.data.robotcar.inputs import MODELS_DIR as RC_MODELS_DIR
from pipeline.data.robotcar.intrinsics import UNDISTORTED_HEIGHT, UNDISTORTED_WIDTH
from pipeline.synthetic import nuscenes_format as nf
from pipeline.synthetic import robotcar_writer
from pipeline.synthetic.generate import Plans
from pipeline.synthetic.paired import FrameRef, Rendered, dataset_conditions, render
from pipeline.utils.atomic import atomic_directory, atomic_write_text
from pipeline.utils.workers import map_unordered

IMAGE_EXT = {"robotcar": ".png", "nuscenes": ns_extract.IMAGE_EXT}


# --------------------------------------------------------------------------------------------------


def robotcar_crop_maps(raw_root: Path, setting: CropSetting) -> rc_images.CropMaps:
    """The extraction's crop maps from a RobotCar raw tree's camera model and LUT."""
    model = rc_raw.read_camera_model(raw_root / RC_MODELS_DIR)
    map_x, map_y = rc_raw.read_distortion_lut(model.lut_path, UNDISTORTED_WIDTH, UNDISTORTED_HEIGHT)
    return rc_images.crop_maps(map_x, map_y, setting, exact=rc_images.EXACT_RESAMPLING)


def robotcar_processed(rendered: Rendered, maps: rc_images.CropMaps) -> bytes:
    """The extractor's PNG of a rendered RobotCar frame."""
    return rc_images.encode_png(rc_images.process_mosaic(rendered.mosaic, maps))


def nuscenes_processed(rendered: Rendered, size: tuple[int, int]) -> bytes:
    """The extractor's JPEG of a rendered CAM_FRONT frame (through the writer's JPEG)."""
    jpeg = nf.encode_jpeg(np.round(np.clip(rendered.rgb, 0, 1) * 255).astype(np.uint8))
    bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    return ns_extract.encode_image(bgr, size)


#: the renderer's state in a render worker (and in this process for one worker): plans, distortion, processing
_WORKER: dict = {}


def processors(raw_root: Path, robotcar_setting: CropSetting,
               nuscenes_size: tuple[int, int]) -> dict[str, Callable[[Rendered], bytes]]:
    """dataset -> the function that turns a render into the extractor's bytes."""
    maps = robotcar_crop_maps(raw_root / "robotcar", robotcar_setting)
    return {"robotcar": partial(robotcar_processed, maps=maps),
            "nuscenes": partial(nuscenes_processed, size=nuscenes_size)}


def processing_description(dataset: str, robotcar_setting: CropSetting, nuscenes_size: tuple[int, int]) -> str:
    if dataset == "robotcar":
        return f"extraction crop {list(robotcar_setting.crop)} -> {list(robotcar_setting.size)}"
    return f"extraction resize to {list(nuscenes_size)}"


def _init_worker(plans: Plans, raw_root: Path, robotcar_setting: CropSetting, nuscenes_size: tuple[int, int]) -> None:
    cv2.setNumThreads(1)
    _WORKER.update(plans=plans, process=processors(raw_root, robotcar_setting, nuscenes_size),
                   distortion={"robotcar": robotcar_writer.distortion_maps(plans.robotcar.profile)})


def render_processed(task: tuple[FrameRef, str]) -> tuple[FrameRef, str, bytes]:
    """``(ref, condition, bytes)``: one frame rendered under one condition and processed as extracted."""
    ref, condition = task
    rendered = render(_WORKER["plans"], ref, condition, _WORKER["distortion"].get(ref.dataset))
    return ref, condition, _WORKER["process"][ref.dataset](rendered)


def write_paired(plans: Plans, refs: dict[str, list[FrameRef]], raw_root: Path, robotcar_setting: CropSetting,
                 nuscenes_size: tuple[int, int], out: Path, source: dict, workers: int = 1) -> dict:
    """Every ``refs[dataset]`` frame under each of the dataset's conditions, processed as extracted, in the
    layout of :mod:`pipeline.data.paired_renders` (``out`` replaced atomically), rendered on ``workers``
    processes (the bytes do not depend on the count); returns frames and conditions per dataset. ``raw_root``
    is the synthetic tree (``<raw_root>/<dataset>``: the raw root of the frames)."""
    conditions = {dataset: dataset_conditions(plans, dataset) for dataset in refs}
    tasks = [(ref, condition) for dataset, frames in refs.items() for ref in frames
             for condition in conditions[dataset]]
    init = (plans, raw_root, robotcar_setting, nuscenes_size)
    summary = {}
    with atomic_directory(out) as tmp:
        if workers > 1:
            results = map_unordered(render_processed, tasks, workers, what="the paired renders",
                                    initializer=_init_worker, initargs=init)
        else:
            _init_worker(*init)
            results = map(render_processed, tasks)
        try:
            for ref, condition, data in results:
                path = paired_renders.image_path(tmp / ref.dataset, condition, ref.name, IMAGE_EXT[ref.dataset])
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
        finally:
            _WORKER.clear()
        for dataset, frames in refs.items():
            record = {"raw_root": str(raw_root / dataset), "source": source, "dataset": dataset,
                      "processing": processing_description(dataset, robotcar_setting, nuscenes_size),
                      "conditions": conditions[dataset], "frames": [ref.name for ref in frames],
                      "image_ext": IMAGE_EXT[dataset]}
            atomic_write_text(tmp / dataset / paired_renders.RECORD_FILE,
                              json.dumps(record, indent=2, sort_keys=True) + "\n")
            summary[dataset] = {"frames": len(frames), "conditions": conditions[dataset]}
    return summary
