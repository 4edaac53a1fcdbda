"""Which frames of a manifest are depth-training samples, and which frames their translations need.

A **sample** is a train frame of condition ``day-clear`` with role ``target``, both temporal
neighbours (``prev_id``, ``next_id``: monodepth2's frame ids 0, -1, +1), and ``md4all_train`` not
false (nuScenes: md4all's moving day-clear subset; RobotCar has no flag, its static frames were dropped
at extraction). The GAN translation stage translates exactly the frames these samples reference, and
the pair stage builds one row per sample, so both read this one definition.
"""

from __future__ import annotations

import pandas as pd

from pipeline.config import SOURCE_CONDITION


def sample_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The training samples of a frame manifest, sorted by sequence and time."""
    keep = (
        (df["split"] == "train")
        & (df["condition"] == SOURCE_CONDITION)
        & (df["role"] == "target")
        & df["prev_id"].notna()
        & df["next_id"].notna()
        & ~(df["md4all_train"].astype("boolean") == False).fillna(False)  # noqa: E712 - null: no flag, keep
    )
    return df[keep].sort_values(["sequence", "timestamp_us", "frame_id"]).reset_index(drop=True)


def frames_to_translate(df: pd.DataFrame) -> pd.DataFrame:
    """Every frame a sample needs (targets and their neighbours), sorted by image path."""
    samples = sample_rows(df)
    ids = set(samples["frame_id"]) | set(samples["prev_id"]) | set(samples["next_id"])
    return df[df["frame_id"].isin(ids)].sort_values("image").reset_index(drop=True)
