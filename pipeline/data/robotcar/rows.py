"""The manifest rows of a run (the schema of :mod:`pipeline.data.manifest`): one per train target, train
neighbour and test frame, with the processed intrinsics, the pose and the translations to the neighbours."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.data import manifest
from pipeline.data.robotcar import groundtruth as gtm
from pipeline.data.robotcar import splits
from pipeline.data.robotcar.intrinsics import Intrinsics
from pipeline.data.robotcar.selection import RunPlan

#: the manifest's ``dataset`` value
DATASET = "robotcar"


def run_rows(plan: RunPlan, k: Intrinsics) -> list[dict]:
    """The rows of ``plan``'s frames (train and test in line order, then ADDS's released test frames), with
    the processed intrinsics ``k``; translations and speed are null where a pose is missing."""
    run = plan.run
    rows = []
    frames = sorted(list(plan.train.frames) + plan.test, key=lambda f: f.index)
    for f in frames:
        i = f.index
        t = int(run.timestamps[i])
        pose = run.t_world_cam[i]
        has_pose = bool(np.isfinite(pose[0, 0]))
        trans, speeds = {}, []
        for name, j in (("prev", f.prev), ("next", f.next)):
            if j is None or not has_pose or not np.isfinite(run.t_world_cam[j, 0, 0]):
                trans[name] = None
                continue
            d = float(np.linalg.norm(run.t_world_cam[j, :3, 3] - pose[:3, 3]))
            trans[name] = d
            speeds.append(d / (abs(int(run.timestamps[j]) - t) / gtm.MICROSECONDS))
        rows.append(
            {
                "dataset": DATASET,
                "sequence": run.name,
                "condition": run.condition,
                "split": f.split,
                "frame_id": str(t),
                "timestamp_us": t,
                "chunk": int(run.chunks[i]),
                "role": f.role,
                "image": f"images/{run.name}/{t}.png",
                "prev_id": None if f.prev is None else str(int(run.timestamps[f.prev])),
                "next_id": None if f.next is None else str(int(run.timestamps[f.next])),
                "fx": k.fx,
                "fy": k.fy,
                "cx": k.cx,
                "cy": k.cy,
                "width": k.width,
                "height": k.height,
                "gt_depth": f"gt/{run.name}/{t}.png" if f.split == splits.SPLIT_TEST else None,
                "T_world_cam": [float(v) for v in pose.reshape(16)] if has_pose else None,
                "translation_prev_m": trans["prev"],
                "translation_next_m": trans["next"],
                "speed_mps": float(np.mean(speeds)) if speeds else None,
                "md4all_train": None,
            }
        )
    for f in plan.released:  # ADDS's released test frames: no timestamp, chunk, neighbours or pose
        rows.append(
            {
                "dataset": DATASET, "sequence": run.name, "condition": run.condition, "split": splits.SPLIT_TEST,
                "frame_id": f.frame_id,
                "timestamp_us": int(f.index),  # the ADDS index (ADDS releases no timestamps; manifest docstring)
                "chunk": None, "role": splits.ROLE_TARGET, "image": f"images/{run.name}/{f.frame_id}.png",
                "prev_id": None, "next_id": None, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                "width": k.width, "height": k.height, "gt_depth": f"gt/{run.name}/{f.frame_id}.png",
                "T_world_cam": None, "translation_prev_m": None, "translation_next_m": None, "speed_mps": None,
                "md4all_train": None,
            }
        )
    return rows


def frame_table(rows: list[dict]) -> pd.DataFrame:
    """The manifest table of ``rows``: the schema's columns, sorted by sequence then timestamp."""
    df = pd.DataFrame(rows, columns=list(manifest.FRAME_COLUMNS))
    for col in ("translation_prev_m", "translation_next_m", "speed_mps"):
        df[col] = df[col].astype("float64")
    return df.sort_values(["sequence", "timestamp_us"], kind="stable").reset_index(drop=True)
