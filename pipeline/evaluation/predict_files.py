"""Depth prediction for image files, folders and videos (``promptmono predict``).

Inputs (:func:`collect_inputs`): image files (``.png .jpg .jpeg .bmp``), folders (their images and videos,
sorted by name; subfolders only with ``recursive``) and video files (``.mp4 .avi .mov .mkv``, read with
``cv2.VideoCapture``; every frame or every k-th). Hidden files (``.name``) in folders are skipped.

Output names, relative to the output folder: ``<stem>`` for an image, ``<video stem>_<frame index:06d>`` for a
video frame (0-based index in the video, also when only every k-th frame is kept); inside a recursively
collected folder the subfolders are kept (``sub/dir/<stem>``) so equal stems of different folders do not meet.
Two inputs that would write the same name are refused before anything is predicted (:func:`check_names`).

Per frame (:func:`predict_paths`), as the evaluation does (:mod:`pipeline.evaluation.inference`): the image is
resized with cv2 INTER_AREA to the network size of the model (``meta["size"]``), the scale-0 sigmoid output
goes through ``disp_to_depth(min_depth, max_depth)`` of the model, and the scaled disparity is resized back to
the frame's own size with cv2 bilinear (Monodepth2's ``disparity_bilinear``); depth is its inverse. Written
(atomically): ``<name>_depth.png``, the disparity colour-mapped with magma (robust 5-95 % range of each frame,
:func:`pipeline.utils.colour.colourise`), and with ``save_npy`` ``<name>_depth.npy``, float32 depth (H, W).

``relative`` depth is in the model's units: a self-supervised model with a learned pose is scale-ambiguous
(evaluation median-scales it). ``metric`` writes the same numbers, but only for a model whose scale is
metric (:func:`is_metric`: a PromptMono model trained with ``pose.source: gt`` or ``loss.velocity_weight > 0``).
"""

from __future__ import annotations

import io
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Literal, Sequence

import cv2
import numpy as np
import torch
from tqdm import tqdm

from pipeline.data.errors import DataError
from pipeline.data.images import network_rgb
from pipeline.evaluation.inference import predict_disparity
from pipeline.utils.atomic import atomic_write_bytes
from pipeline.utils.colour import colourise

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv")
SAVE_NPY_MODES = ("none", "relative", "metric")
#: appended to an input's output name
DEPTH_SUFFIX = "_depth"
#: digits of the frame index in a video frame's output name
FRAME_INDEX_DIGITS = 6

SaveNpy = Literal["none", "relative", "metric"]


@dataclass(frozen=True)
class Source:
    """One input file and the output name (POSIX, relative to the output folder, no suffix) it predicts to."""

    path: Path
    name: str
    kind: Literal["image", "video"]
    every_nth: int = 1


def _kind(path: Path) -> str | None:
    suffix = path.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        return "image"
    if suffix in VIDEO_SUFFIXES:
        return "video"
    return None


def _folder_files(folder: Path, recursive: bool) -> list[Path]:
    files = folder.rglob("*") if recursive else folder.iterdir()
    keep = []
    for f in files:
        rel = f.relative_to(folder)
        if any(part.startswith(".") for part in rel.parts) or not f.is_file() or _kind(f) is None:
            continue
        keep.append(f)
    return sorted(keep, key=lambda f: f.relative_to(folder).as_posix())


def collect_inputs(paths: Iterable[str | Path], recursive: bool = False, every_nth: int = 1) -> list[Source]:
    """The :class:`Source` list of PATH arguments, in argument order (folders sorted by name).

    DataError for a missing path, a file of another type, an empty folder or colliding output names.
    The same file named twice (directly and through its folder) is kept once.
    """
    if every_nth < 1:
        raise DataError(f"every_nth: expected a frame step >= 1, got {every_nth}")
    sources: list[Source] = []
    seen: set[Path] = set()
    for arg in paths:
        arg = Path(arg)
        if arg.is_dir():
            files = _folder_files(arg, recursive)
            if not files:
                raise DataError(f"{arg}: expected images ({' '.join(IMAGE_SUFFIXES)}) or videos "
                                f"({' '.join(VIDEO_SUFFIXES)}) in the folder{' or below' if recursive else ''}, "
                                "got none")
            entries = [(f, f.relative_to(arg).with_suffix("").as_posix()) for f in files]
        elif arg.is_file():
            if _kind(arg) is None:
                raise DataError(f"{arg}: expected an image ({' '.join(IMAGE_SUFFIXES)}) or a video "
                                f"({' '.join(VIDEO_SUFFIXES)}), got {arg.suffix or 'no suffix'}")
            entries = [(arg, arg.stem)]
        else:
            raise DataError(f"{arg}: expected an image, a video or a folder, got no such path")
        for f, name in entries:
            if f.resolve() in seen:
                continue
            seen.add(f.resolve())
            kind = _kind(f)
            sources.append(Source(f, name, kind, every_nth if kind == "video" else 1))
    check_names(sources)
    return sources


def frame_name(video_name: str, index: int) -> str:
    """Output name of frame ``index`` of a video: ``<video name>_<index:06d>``."""
    return f"{video_name}_{index:0{FRAME_INDEX_DIGITS}d}"


def check_names(sources: Sequence[Source]) -> None:
    """DataError when two inputs would write the same output file (never overwrite one with another)."""
    images: dict[str, Path] = {}
    videos: dict[str, Path] = {}
    for s in sources:
        table = images if s.kind == "image" else videos
        if s.name in table:
            raise DataError(f"{s.path}: writes the same output name {s.name!r} as {table[s.name]}; rename one or "
                            "predict them into separate --out folders")
        table[s.name] = s.path
    for name, path in images.items():
        match = re.fullmatch(rf"(.+)_\d{{{FRAME_INDEX_DIGITS}}}", name)
        if match and match.group(1) in videos:
            raise DataError(f"{path}: its output name {name!r} is also a frame name of video "
                            f"{videos[match.group(1)]}; rename one or predict them into separate --out folders")


def is_metric(meta: dict) -> bool:
    """Whether a model's depth is metric: PromptMono trained with GT poses or velocity supervision."""
    return meta.get("kind") == "promptmono" and (
        meta.get("pose_source") == "gt" or (meta.get("velocity_weight") or 0) > 0
    )


def _video_frames(source: Source) -> Iterator[tuple[str, np.ndarray]]:
    capture = cv2.VideoCapture(str(source.path))
    if not capture.isOpened():
        raise DataError(f"{source.path}: expected a video cv2.VideoCapture can read, got one it cannot open")
    try:
        for index in itertools.count():
            if not capture.grab():
                break
            if index % source.every_nth:
                continue  # grabbed, not decoded
            ok, frame = capture.retrieve()
            if not ok or frame is None:
                raise DataError(f"{source.path}: expected a decodable frame {index}, got none")
            yield frame_name(source.name, index), frame
    finally:
        capture.release()


def iter_frames(sources: Sequence[Source]) -> Iterator[tuple[str, np.ndarray]]:
    """``(output name, BGR uint8 (H, W, 3))`` of every image and every kept video frame, in order."""
    for source in sources:
        if source.kind == "video":
            yield from _video_frames(source)
            continue
        image = cv2.imread(str(source.path), cv2.IMREAD_COLOR)
        if image is None:
            raise DataError(f"{source.path}: expected a readable image, got none")
        yield source.name, image


def expected_frames(sources: Sequence[Source]) -> int:
    """Frames :func:`iter_frames` should yield (video lengths as their containers state them)."""
    total = 0
    for source in sources:
        if source.kind == "image":
            total += 1
            continue
        capture = cv2.VideoCapture(str(source.path))
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if capture.isOpened() else 0
        capture.release()
        total += math.ceil(max(count, 0) / source.every_nth)
    return total


def network_input(bgr: np.ndarray, size: Sequence[int]) -> np.ndarray:
    """RGB float32 ``(3, H, W)`` in [0, 1] of a BGR uint8 frame, INTER_AREA-resized to ``size`` = (W, H)."""
    return np.ascontiguousarray(network_rgb(bgr, tuple(size)).transpose(2, 0, 1))


def _batches(items: Iterator, size: int) -> Iterator[list]:
    while batch := list(itertools.islice(items, size)):
        yield batch


def _png_bytes(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise DataError("cv2.imencode: expected to encode a PNG, got a failure")
    return buf.tobytes()


def _npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array.astype(np.float32), allow_pickle=False)
    return buf.getvalue()


def predict_paths(
    net: torch.nn.Module,
    meta: dict,
    inputs: Sequence[Source],
    out_dir: str | Path,
    save_npy: SaveNpy = "none",
    batch_size: int = 4,
    device: str | torch.device = "cpu",
    progress: bool = True,
) -> list[Path]:
    """Predict every input (:func:`collect_inputs`) into ``out_dir``; the files written, in input order.

    ``net``/``meta`` as :func:`pipeline.evaluation.inference.load_depth_model` returns them (the net is moved
    to ``device``). ``save_npy``: none | relative | metric (metric: DataError unless :func:`is_metric`).
    """
    if save_npy not in SAVE_NPY_MODES:
        raise DataError(f"save_npy: expected one of {' | '.join(SAVE_NPY_MODES)}, got {save_npy!r}")
    if save_npy == "metric" and not is_metric(meta):
        raise DataError(f"{meta.get('path')}: this model is scale-ambiguous (self-supervised with a learned pose, "
                        "no velocity supervision), its depth is not metric; save it with npy 'relative' "
                        "(and scale it, e.g. by the median ratio to ground truth)")
    if batch_size < 1:
        raise DataError(f"batch_size: expected >= 1, got {batch_size}")
    check_names(inputs)
    out_dir = Path(out_dir)
    net = net.to(torch.device(device)).eval()
    size = meta["size"]
    written: list[Path] = []
    bar = tqdm(total=expected_frames(inputs), unit="frame", desc="predict", disable=not progress)
    with bar:
        for batch in _batches(iter_frames(inputs), batch_size):
            images = torch.from_numpy(np.stack([network_input(bgr, size) for _, bgr in batch]))
            disparities = predict_disparity(net, images, meta["min_depth"], meta["max_depth"])
            for (name, bgr), disp in zip(batch, disparities):
                h, w = bgr.shape[:2]
                disp = cv2.resize(disp, (w, h), interpolation=cv2.INTER_LINEAR)
                target = out_dir / f"{name}{DEPTH_SUFFIX}.png"
                atomic_write_bytes(target, _png_bytes(colourise(disp)))
                written.append(target)
                if save_npy != "none":
                    target = out_dir / f"{name}{DEPTH_SUFFIX}.npy"
                    atomic_write_bytes(target, _npy_bytes(1.0 / disp))
                    written.append(target)
            bar.update(len(batch))
    return written
