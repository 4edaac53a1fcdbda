"""The training sample table of one dataset for ``train.data`` (paper Table 1's "train data" rows).

- ``translated`` (the paper's setting): the pair manifest (``data/pairs/<dataset>.parquet``): easy =
  day-clear, hard = the day image or one of its translations, drawn per minibatch (paper §3.2.1).
- ``day``: the same day-clear samples with the hard view always the day image itself: plain
  Monodepth2 on day data (L_sd is then zero by construction).
- ``night``: real train frames of every non-day condition (RobotCar night; nuScenes night and
  day-rain), easy = hard = the real image (the "night only" rows).

Each row carries the three easy images, the hard target image of every view, the intrinsics at the
stored image size, the ego translation norms (weak velocity supervision) and the camera-to-world poses
of target and sources from the frame manifest (``pose.source: gt``: VO/INS on RobotCar, ego poses on
nuScenes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config import IDENTITY_VIEW, SOURCE_CONDITION
from pipeline.data.errors import DataError
from pipeline.data.manifest import pose_matrix
from pipeline.data.pairs import HARD_CONDITIONS

SLOTS = ("target", "prev", "next")
COLUMNS = (
    "sequence", "target_id", "prev_id", "next_id", "easy_target", "easy_prev", "easy_next",
    "fx", "fy", "cx", "cy", "width", "height", "translation_prev_m", "translation_next_m",
)


class TrainDataError(DataError):
    """Training inputs that do not fit together: names the file and the fix."""


def _poses(table: pd.DataFrame, frames: pd.DataFrame) -> dict[str, np.ndarray]:
    by_id = frames.set_index("frame_id")["T_world_cam"]
    out = {}
    for slot, col in (("target", "target_id"), ("prev", "prev_id"), ("next", "next_id")):
        missing = sorted(set(table[col]) - set(by_id.index))
        if missing:
            raise TrainDataError(f"frame manifest: {col} {missing[:5]} of the samples are not in frames.parquet "
                                 f"(were pairs built from another extraction? re-run `dvc repro pairs`)")
        out[slot] = np.stack([pose_matrix(v) for v in by_id.loc[table[col]]]).astype(np.float64)
    return out


def _night_table(frames: pd.DataFrame, frames_dir: Path) -> pd.DataFrame:
    keep = (
        (frames["split"] == "train") & (frames["condition"] != SOURCE_CONDITION) & (frames["role"] == "target")
        & frames["prev_id"].notna() & frames["next_id"].notna()
    )
    rows = frames[keep].sort_values(["sequence", "timestamp_us", "frame_id"]).reset_index(drop=True)
    image = frames.set_index("frame_id")["image"]
    out = pd.DataFrame({"sequence": rows["sequence"], "target_id": rows["frame_id"],
                        "prev_id": rows["prev_id"], "next_id": rows["next_id"]})
    for slot, col in (("target", "frame_id"), ("prev", "prev_id"), ("next", "next_id")):
        out[f"easy_{slot}"] = [(frames_dir / p).as_posix() for p in image.loc[rows[col]]]
    for col in ("fx", "fy", "cx", "cy", "width", "height", "translation_prev_m", "translation_next_m"):
        out[col] = rows[col].to_numpy()
    return out


def training_table(
    data: str, pairs: pd.DataFrame, pairs_meta: dict, frames: pd.DataFrame, frames_dir: Path
) -> tuple[pd.DataFrame, dict[str, np.ndarray], dict[str, float], dict[str, list[str]]]:
    """``(table, poses, view_probabilities, hard_targets)`` for ``train.data = data``.

    ``poses[slot]`` is (N, 4, 4) camera-to-world; ``view_probabilities`` maps view -> probability
    (``identity`` = the easy image); ``hard_targets[view]`` lists the hard target image per row."""
    if data == "night":
        table = _night_table(frames, frames_dir)
        if table.empty:
            raise TrainDataError(f"{frames_dir}/frames.parquet: no non-day train targets with both neighbours "
                                 "(train.data=night needs the night/rain runs extracted)")
        probs = {IDENTITY_VIEW: 1.0}
    else:
        table = pairs.loc[:, [c for c in COLUMNS]].reset_index(drop=True)
        if table.empty:
            raise TrainDataError("pair manifest: no samples (re-run `promptmono pairs`)")
        probs = dict(pairs_meta.get("hard_views") or {IDENTITY_VIEW: 1.0}) if data == "translated" else {
            IDENTITY_VIEW: 1.0}
    hard = {IDENTITY_VIEW: table["easy_target"].tolist()}
    for view in probs:
        if view == IDENTITY_VIEW:
            continue
        if view not in HARD_CONDITIONS or f"hard_{view}_target" not in pairs.columns:
            raise TrainDataError(f"pair manifest: hard view {view!r} has no image column")
        col = pairs[f"hard_{view}_target"]
        if col.isna().any():
            raise TrainDataError(f"pair manifest: hard view {view!r} is null for {int(col.isna().sum())} samples "
                                 "(translate that condition, or give it weight 0 in pairs.<dataset>.hard_views)")
        hard[view] = col.tolist()
    missing = [p for p in table["easy_target"].head(3) if not Path(p).is_file()]
    if missing:
        raise TrainDataError(f"image {missing[0]} does not exist (run from the repository root, or re-run "
                             "`dvc repro` to restore the frames)")
    poses = _poses(table, frames)
    return table, poses, {k: float(v) for k, v in sorted(probs.items())}, hard
