"""frames.parquet round trips, including frames without a pose (a real RobotCar frame outside VO/INS, or ADDS's
released test set, which has no poses): pyarrow cannot store nulls in a fixed-size list column."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from pipeline.data.manifest import FRAME_COLUMNS, ManifestError, pose_matrix, read_frames, write_frames


def _frames(poses) -> pd.DataFrame:
    rows = []
    for i, pose in enumerate(poses):
        rows.append({
            "dataset": "robotcar", "sequence": "run", "condition": "day-clear", "split": "test",
            "frame_id": str(1000 + i), "timestamp_us": 1000 + i, "chunk": None, "role": "target",
            "image": f"images/run/{i}.png", "prev_id": None, "next_id": None, "fx": 1.0, "fy": 1.0, "cx": 0.5,
            "cy": 0.5, "width": 4, "height": 2, "gt_depth": None, "T_world_cam": pose, "translation_prev_m": None,
            "translation_next_m": None, "speed_mps": None, "md4all_train": None,
        })
    return pd.DataFrame(rows, columns=list(FRAME_COLUMNS))


def test_poses_round_trip_with_frames_that_have_none(tmp_path):
    eye = [float(v) for v in np.eye(4).reshape(16)]
    moved = list(eye)
    moved[11] = 2.5
    write_frames(tmp_path / "frames.parquet", _frames([eye, None, moved]), {"dataset": "robotcar"})
    df, meta = read_frames(tmp_path / "frames.parquet")
    assert meta == {"dataset": "robotcar"}
    assert df["T_world_cam"].isna().tolist() == [False, True, False]
    assert np.array_equal(pose_matrix(df["T_world_cam"][2]), np.asarray(moved).reshape(4, 4))


@pytest.mark.parametrize("pose", [[0.0] * 15, [0.0] * 15 + [math.nan], [0.0] * 15 + [math.inf]])
def test_a_pose_that_is_not_16_finite_values_is_refused(tmp_path, pose):
    with pytest.raises(ManifestError, match="T_world_cam of 1 rows is not 16 finite values"):
        write_frames(tmp_path / "frames.parquet", _frames([pose]), {"dataset": "robotcar"})
    assert not (tmp_path / "frames.parquet").exists()
