"""Clusters of the test set: groups of test images that are correlated with one another.

Neighbouring frames of one drive show nearly the same street, so they are not independent samples.
Wherever the test images are resampled or held out (the cluster bootstrap of ``claims.py``, the
leave-one-cluster-out mean-depth baseline of ``evaluate.py``), whole clusters move together. This
module is the one definition of a cluster (:func:`frame_clusters`); a label is unique over the dataset.

- **nuScenes**: the scene (manifest ``sequence``). Its keyframes share one 20 s drive.
- **RobotCar**: a stretch of the route within one run (manifest ``sequence``). The run's test targets,
  in timestamp order, are cut into stretches of travelled distance: a stretch starts at a frame and
  takes the following frames while the distance travelled from its first frame (the sum of the
  steps between consecutive frames' ``T_world_cam`` positions) stays below ``stretch_m``. A new
  stretch also starts after a time step longer than ``STRETCH_GAP_S`` (frames missing between
  them, e.g. a chunk that was not extracted, so their step no longer measures the route driven), and
  where the frames switch between having a pose and not having one. Frames without a pose (outside
  the pose source's span; ADDS's released test set, which has none) form stretches of
  ``fallback_frames`` consecutive frames instead.

The cut itself lives in ``pipeline/data/stretches.py``, shared with the synthetic world's realism
figures. The stretch length is a travelled distance, so a stop (a car waiting at a junction) keeps its frames
in one stretch, however long it lasts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import pandas as pd

from pipeline.data.manifest import read_frames
from pipeline.data.stretches import STRETCH_GAP_S, stretch_indices  # noqa: F401  (re-exported)
from pipeline.evaluation.testset import FRAMES_FILE


def cluster_unit(dataset: str, stretch_m: float, fallback_frames: int) -> str:
    """What one cluster of ``dataset`` is, in words (for reports and the metrics JSON)."""
    if dataset == "nuscenes":
        return "scene"
    return (f"stretch of {stretch_m:g} m of a run (frames without a pose: {fallback_frames} consecutive "
            "frames)")


def cluster_plural(dataset: str) -> str:
    """The clusters of ``dataset`` in one plural word: ``scenes`` (nuScenes), ``stretches`` (RobotCar)."""
    return "scenes" if dataset == "nuscenes" else "stretches"


def _position(pose) -> Optional[np.ndarray]:
    """Camera centre of a manifest ``T_world_cam`` (16 row-major values), None for a frame without a pose."""
    if pose is None or (np.isscalar(pose) and pd.isna(pose)):
        return None
    return np.asarray(pose, dtype=np.float64).reshape(4, 4)[:3, 3]


def frame_clusters(frames: pd.DataFrame, stretch_m: float, fallback_frames: int) -> dict[str, str]:
    """Test frame id (``split == "test"``, ``role == "target"``) -> cluster label, from a frames table
    (``pipeline/data/manifest.py``): ``<scene>`` on nuScenes, ``<run>/<stretch index>`` on RobotCar."""
    test = frames[(frames["split"] == "test") & (frames["role"] == "target")]
    if test.empty:
        return {}
    datasets = sorted(set(test["dataset"]))
    if len(datasets) != 1:
        raise ValueError(f"expected the test frames of one dataset, got {datasets}")
    ids = test["frame_id"].astype(str)
    if datasets[0] == "nuscenes":
        return dict(zip(ids, test["sequence"].astype(str)))
    out: dict[str, str] = {}
    for seq, run in test.assign(frame_id=ids).sort_values(["sequence", "timestamp_us"]).groupby("sequence"):
        positions = [_position(p) for p in run["T_world_cam"]]
        stretches = stretch_indices(run["timestamp_us"].tolist(), positions, stretch_m, fallback_frames)
        out.update({fid: f"{seq}/{k}" for fid, k in zip(run["frame_id"], stretches)})
    return out


def read_frame_clusters(frames_dir: str | Path, stretch_m: float, fallback_frames: int) -> dict[str, str]:
    """:func:`frame_clusters` of the frame folder ``frames_dir`` (its ``frames.parquet``)."""
    frames, _ = read_frames(Path(frames_dir) / FRAMES_FILE)
    return frame_clusters(frames, stretch_m, fallback_frames)
