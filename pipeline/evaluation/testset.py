"""The test frames of an extracted frame folder and their ground-truth depth at evaluation resolution.

Test frames = manifest rows with ``split == "test"`` and ``role == "target"`` (``pipeline/data/manifest.py``);
those without ``gt_depth`` are counted and left out. GT is compared at its own resolution, never resized
(docs/reference/datasets.md §1.7, §2.3):

- RobotCar: the 16-bit PNG of the full undistorted 1280x960 image (``decode_depth_png``) cropped to the
  frames' extraction crop ``setting.crop = [x0, y0, w, h]`` (frames.parquet metadata), i.e. the field of
  view of the network input;
- nuScenes: the sparse LiDAR map at the full 1600x900 (``load_sparse_depth``); the images are the full
  frame resized, so there is no crop.

Condition keys of the metrics (:data:`CONDITION_KEYS`): RobotCar ``day-clear`` -> ``day`` and ``night`` ->
``night`` (paper Table 1's Day / Night blocks); nuScenes keeps ``day-clear``, ``night``, ``day-rain``
(Table 2's columns; ``night`` = night-clear + night-rain as in md4all, docs/reference/datasets.md §2.1).

A *translated* condition (:func:`translated_key`: ``night_translated``, ``day-rain_translated``) holds the day
test frames translated to that condition by the dataset's CycleGAN (``eval.translated_day_test``,
``pipeline/evaluation/translated.py``): the day frames' ids, GT and clusters with another image. Its frames keep
their day frame id, so within a test set a frame is identified by :attr:`EvalFrame.key`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from pipeline.data.depth_png import decode_depth_png
from pipeline.data.errors import DataError
from pipeline.data.manifest import read_frames
from pipeline.data.nuscenes.groundtruth import load_sparse_depth, read_sparse_depth

#: manifest condition -> metrics key, in table order (module docstring)
CONDITION_KEYS: dict[str, dict[str, str]] = {
    "robotcar": {"day-clear": "day", "night": "night"},
    "nuscenes": {"day-clear": "day-clear", "night": "night", "day-rain": "day-rain"},
}
FRAMES_FILE = "frames.parquet"
#: the metrics key of a challenging condition's translated day frames: the condition's key + this
TRANSLATED_SUFFIX = "_translated"


def translated_key(condition: str) -> str:
    """Metrics key of the day test frames translated to ``condition`` (a metrics key): ``night_translated``."""
    return condition + TRANSLATED_SUFFIX


def is_translated(condition: str) -> bool:
    """Whether a metrics key names translated day frames (:func:`translated_key`)."""
    return condition.endswith(TRANSLATED_SUFFIX)


def rendered_key(condition: str) -> str:
    """The condition a translated key stands beside (``night_translated`` -> ``night``); others unchanged."""
    return condition[: -len(TRANSLATED_SUFFIX)] if is_translated(condition) else condition


@dataclass(frozen=True)
class EvalFrame:
    frame_id: str  # the manifest's frame id (a translated frame keeps its day frame's)
    condition: str  # metrics key (CONDITION_KEYS, or translated_key of one)
    image: Path  # the extracted network-side image (or its translation)
    gt: Path

    @property
    def key(self) -> str:
        """Unique within a test set: the frame id, prefixed by the condition for a translated frame."""
        return f"{self.condition}:{self.frame_id}" if is_translated(self.condition) else self.frame_id


@dataclass(frozen=True)
class TestSet:
    dataset: str
    frames: tuple[EvalFrame, ...]
    conditions: tuple[str, ...]  # metrics keys present in the test split, in table order
    image_size: tuple[int, int]  # extracted image [w, h]
    gt_size: tuple[int, int]  # evaluation GT [w, h] (after the crop)
    crop: Optional[tuple[int, int, int, int]]  # RobotCar extraction crop [x0, y0, w, h]; None: full frame
    setting: Optional[str]  # RobotCar extraction setting name (M | Mstar | paper)
    no_gt: dict[str, int]  # condition -> test targets without GT (left out)
    #: the extraction's test-split counts that differ from the protocol's published ones (its warnings)
    count_warnings: tuple[str, ...] = ()

    def of(self, condition: str) -> list[EvalFrame]:
        return [f for f in self.frames if f.condition == condition]


def _robotcar_crop(meta: dict, where: Path) -> tuple[tuple[int, int, int, int], Optional[str]]:
    setting = meta.get("setting") or {}
    crop = setting.get("crop")
    if not crop or len(crop) != 4:
        raise DataError(f"{where}: expected the extraction crop in the metadata (setting.crop), got {setting!r}; "
                        "re-run the extract stage")
    return tuple(int(v) for v in crop), setting.get("name")


def read_test_set(frames_dir: str | Path, dataset: str) -> TestSet:
    """The test frames of ``frames_dir`` (``frames.parquet`` + images + gt); DataError on a bad folder."""
    frames_dir = Path(frames_dir)
    if dataset not in CONDITION_KEYS:
        raise DataError(f"dataset {dataset!r}: expected one of {sorted(CONDITION_KEYS)}")
    path = frames_dir / FRAMES_FILE
    df, meta = read_frames(path)
    found = sorted(set(df["dataset"]))
    if found != [dataset]:
        raise DataError(f"{path}: expected {dataset} frames, got {found}")
    test = df[(df["split"] == "test") & (df["role"] == "target")]
    if test.empty:
        raise DataError(f"{path}: no test targets (split == 'test', role == 'target') to evaluate")
    keys = CONDITION_KEYS[dataset]
    unknown = sorted(set(test["condition"]) - set(keys))
    if unknown:
        raise DataError(f"{path}: test conditions {unknown} have no metrics key for {dataset}; known {sorted(keys)}")
    conditions = tuple(key for cond, key in keys.items() if (test["condition"] == cond).any())
    has_gt = test["gt_depth"].notna()
    no_gt = {key: int(((test["condition"] == cond) & ~has_gt).sum()) for cond, key in keys.items()
             if key in conditions}
    test = test[has_gt]
    if test.empty:
        raise DataError(f"{path}: no test target has GT depth (gt_depth is null everywhere)")
    frames = tuple(
        EvalFrame(frame_id=str(r.frame_id), condition=keys[r.condition], image=frames_dir / r.image,
                  gt=frames_dir / r.gt_depth)
        for r in test.itertuples(index=False)
    )
    sizes = sorted({(int(w), int(h)) for w, h in zip(test["width"], test["height"])})
    if len(sizes) != 1:
        raise DataError(f"{path}: test images of several sizes {sizes}; expected one")
    if dataset == "robotcar":
        crop, setting = _robotcar_crop(meta, path)
        gt_size = (crop[2], crop[3])
    else:
        crop, setting = None, None
        first = read_sparse_depth(frames[0].gt)
        gt_size = (first.width, first.height)
    warnings = tuple(w for w in (meta.get("published_counts") or {}).get("warnings", []) if w.startswith("test "))
    return TestSet(dataset=dataset, frames=frames, conditions=conditions, image_size=sizes[0], gt_size=gt_size,
                   crop=crop, setting=setting, no_gt=no_gt, count_warnings=warnings)


def load_gt(frame: EvalFrame, test_set: TestSet) -> np.ndarray:
    """float32 GT depth (m, 0 = none) of ``frame`` at the evaluation resolution ``test_set.gt_size`` (h, w)."""
    if test_set.dataset == "robotcar":
        depth = decode_depth_png(frame.gt)
        x0, y0, w, h = test_set.crop
        if y0 + h > depth.shape[0] or x0 + w > depth.shape[1]:
            raise DataError(f"{frame.gt}: GT {depth.shape[1]}x{depth.shape[0]} does not contain the crop "
                            f"{list(test_set.crop)}")
        depth = depth[y0:y0 + h, x0:x0 + w]
    else:
        depth = load_sparse_depth(frame.gt)
    w, h = test_set.gt_size
    if depth.shape != (h, w):
        raise DataError(f"{frame.gt}: GT is {depth.shape[1]}x{depth.shape[0]}, expected {w}x{h} like the other "
                        "test frames")
    return depth
