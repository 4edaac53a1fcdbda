"""ADDS's released RobotCar test sets as a run's test frames (Table 1 M rows).

ADDS (LINA-lln/ADDS-DepthNet; PaddleVideo's ADDS docs) releases its 451 day and 411 night test frames as
folders of images named by a 10-digit index, ``day_val_451/0000030525.png``, with the GT of each in the
sibling folder ``day_val_451_gt/0000030525.png`` (16-bit PNG, metres x 256, the undistorted 1280x960 frame;
docs/reference/datasets.md §1.3, §1.4). About 40 % of the names carry a prefix other than ``0000`` and cannot be mapped
to the two traversals' timestamps (the mapping route's limit), so this route reads the released files directly:
no timestamps, no poses (the pose metrics skip these frames), GT as released.

**Assumptions about files we have never seen** (docs/real_data.md says the same next to the step):
the released images are RGB (or BGR-decodable) PNG or JPEG files of the ADDS crop (rows 160-800 of the
undistorted 1280x960 frame) at any size of its 2:1 aspect (LINA-lln/ADDS-DepthNet#10: "already cropped and resized";
512x256 expected), or full 1280x960 undistorted frames (cropped here); anything else is refused. The GT
folder is ``<image folder>_gt`` with one ``<index>.png`` per image.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.data.errors import DataError
from pipeline.data.images import read_bgr

#: the released image folder's GT sibling: <folder><suffix>
GT_FOLDER_SUFFIX = "_gt"
#: image file types looked for in a released folder
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
#: the released names: a 10-digit index (docs/reference/datasets.md §1.3)
_INDEX = re.compile(r"^\d{10}$")
#: the setting whose crop the released images are in
RELEASE_SETTING = "M"
#: the undistorted frame the GT (and full-frame released images) come in
FULL_SIZE = (1280, 960)


@dataclass(frozen=True)
class ReleasedFrame:
    run: str
    index: str  # the ADDS 10-digit name
    image: Path
    gt: Path

    @property
    def frame_id(self) -> str:
        return f"adds-{self.index}"


def gt_folder(folder: Path) -> Path:
    return folder.with_name(folder.name + GT_FOLDER_SUFFIX)


def list_released(run: str, folder: str | Path, names: list[str] | None = None) -> list[ReleasedFrame]:
    """The released frames of ``folder`` (every ``<10-digit index>`` image, or only ``names``, an ADDS list's
    indices), with their GT files; a missing folder, image or GT is a DataError naming it."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: expected ADDS's released test images of run {run} "
                        "(extract.robotcar.adds_release), got no such directory")
    gts = gt_folder(folder)
    if not gts.is_dir():
        raise DataError(f"{gts}: expected the GT folder of {folder.name} (ADDS ships it as {gts.name}.7z), got no "
                        "such directory")
    images = {p.stem: p for p in sorted(folder.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES and
              _INDEX.match(p.stem)}
    if not images:
        raise DataError(f"{folder}: expected images named <10-digit index>.png (ADDS), got none")
    wanted = sorted(images) if names is None else list(names)
    frames = []
    for index in wanted:
        if index not in images:
            raise DataError(f"{folder / (index + '.png')}: expected the released image of listed frame {index}, "
                            "got no such file")
        gt = gts / f"{index}.png"
        if not gt.is_file():
            raise DataError(f"{gt}: expected the released GT of frame {index}, got no such file")
        frames.append(ReleasedFrame(run, index, images[index], gt))
    return sorted(frames, key=lambda f: f.index)


def process_released_image(src: Path, size: tuple[int, int], crop: tuple[int, int, int, int]) -> np.ndarray:
    """BGR image at ``size`` (w, h): a released crop resized (INTER_AREA) if needed, or a full undistorted
    frame cropped to ``crop`` first; any other shape is a DataError naming the file."""
    image = read_bgr(src, "released ADDS test image")
    h, w = image.shape[:2]
    x0, y0, cw, ch = crop
    if (w, h) == FULL_SIZE:
        image = image[y0:y0 + ch, x0:x0 + cw]
    elif w * ch != h * cw:
        g = math.gcd(cw, ch)
        raise DataError(f"{src}: expected a released ADDS test image of the {cw}x{ch} crop's {cw // g}:{ch // g} "
                        f"aspect (e.g. {size[0]}x{size[1]}) or a full {FULL_SIZE[0]}x{FULL_SIZE[1]} frame, got {w}x{h}")
    if (image.shape[1], image.shape[0]) == tuple(size):
        return np.ascontiguousarray(image)
    return cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA)
