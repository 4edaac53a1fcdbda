"""The frame manifest (``frames.parquet``) that every extractor writes and every later stage reads.

One row per frame.  Targets (frames a sample is built around) and neighbour-only frames (e.g.
nuScenes sweeps referenced as temporal neighbours) are both rows, so the manifest is
self-contained: every ``prev_id`` / ``next_id`` resolves to a row of the same ``dataset``.

Columns (``FRAME_COLUMNS``; nullable where a dataset has no value):

==================  =========  ==============================================================
dataset             str        ``robotcar`` | ``nuscenes``
sequence            str        RobotCar run folder / nuScenes scene name
condition           str        ``day-clear`` | ``night`` | ``day-rain``
split               str        ``train`` | ``test``
frame_id            str        RobotCar: raw timestamp (``adds-<index>``: ADDS's released test set); nuScenes:
                               CAM_FRONT sample_data token
timestamp_us        int64      UNIX microseconds (ADDS's released test frames: their index; no time is released)
chunk               Int64      RobotCar download chunk (null for nuScenes)
role                str        ``target`` | ``neighbour`` (a neighbour-only frame)
image               str        processed image, relative to the output folder
prev_id, next_id    str        temporal neighbours (null at run/scene ends)
fx, fy, cx, cy      float64    intrinsics of the processed image (pixel centres at integers)
width, height       int32      processed image size
gt_depth            str        relative path of the GT depth (test targets), else null
T_world_cam         list[16]   camera-to-world pose (row-major 4x4; camera x right, y down, z fwd)
translation_prev_m  float64    ego translation norm to the previous neighbour (velocity supervision)
translation_next_m  float64    ... to the next neighbour
speed_mps           float64    mean ego speed over the neighbours
md4all_train        bool       nuScenes: in the md4all depth-training subset (day-clear, >= 0.5 m/s)
==================  =========  ==============================================================

The raw root's fingerprint and the params used are stored in the parquet schema metadata under
``promptmono`` (a JSON object).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.utils.atomic import atomic_write_bytes

CONDITIONS = ("day-clear", "night", "day-rain")
SPLITS = ("train", "test")
ROLES = ("target", "neighbour")
METADATA_KEY = b"promptmono"

FRAME_SCHEMA = pa.schema(
    [
        ("dataset", pa.string()),
        ("sequence", pa.string()),
        ("condition", pa.string()),
        ("split", pa.string()),
        ("frame_id", pa.string()),
        ("timestamp_us", pa.int64()),
        ("chunk", pa.int64()),
        ("role", pa.string()),
        ("image", pa.string()),
        ("prev_id", pa.string()),
        ("next_id", pa.string()),
        ("fx", pa.float64()),
        ("fy", pa.float64()),
        ("cx", pa.float64()),
        ("cy", pa.float64()),
        ("width", pa.int32()),
        ("height", pa.int32()),
        ("gt_depth", pa.string()),
        # a variable-size list, 16 values checked by validate_frames: pyarrow cannot store nulls (a frame without
        # a pose) in a fixed-size list column of a parquet file
        ("T_world_cam", pa.list_(pa.float64())),
        ("translation_prev_m", pa.float64()),
        ("translation_next_m", pa.float64()),
        ("speed_mps", pa.float64()),
        ("md4all_train", pa.bool_()),
    ]
)
FRAME_COLUMNS = tuple(FRAME_SCHEMA.names)
#: a row-major 4x4 pose
POSE_VALUES = 16
_REQUIRED = ("dataset", "sequence", "condition", "split", "frame_id", "timestamp_us", "role", "image",
             "fx", "fy", "cx", "cy", "width", "height")


class ManifestError(ValueError):
    """A frame table that breaks the manifest contract."""


def validate_frames(df: pd.DataFrame, where: str = "frames") -> None:
    """Check the contract: columns, vocabularies, unique ids, resolvable neighbours, positive K."""
    missing = [c for c in FRAME_COLUMNS if c not in df.columns]
    if missing:
        raise ManifestError(f"{where}: missing columns {missing}")
    for col in _REQUIRED:
        if df[col].isna().any():
            raise ManifestError(f"{where}: column {col!r} has nulls in {int(df[col].isna().sum())} rows")
    for col, allowed in (("condition", CONDITIONS), ("split", SPLITS), ("role", ROLES)):
        bad = sorted(set(df[col]) - set(allowed))
        if bad:
            raise ManifestError(f"{where}: column {col!r} has values {bad}; allowed {list(allowed)}")
    key = df["dataset"] + "/" + df["frame_id"]
    if key.duplicated().any():
        raise ManifestError(f"{where}: duplicate frame ids {key[key.duplicated()].head(3).tolist()}")
    known = set(key)
    for col in ("prev_id", "next_id"):
        refs = df[col].notna()
        dangling = ~(df["dataset"][refs] + "/" + df[col][refs]).isin(known)
        if dangling.any():
            raise ManifestError(f"{where}: {col} of {int(dangling.sum())} rows names no frame of the manifest")
    if (df[["fx", "fy"]] <= 0).any().any() or (df[["width", "height"]] <= 0).any().any():
        raise ManifestError(f"{where}: intrinsics and sizes must be positive")
    poses = df["T_world_cam"][df["T_world_cam"].notna()]
    bad_pose = [i for i, p in poses.items() if len(p) != POSE_VALUES or not np.all(np.isfinite(np.asarray(p, float)))]
    if bad_pose:
        raise ManifestError(f"{where}: T_world_cam of {len(bad_pose)} rows is not {POSE_VALUES} finite values "
                            f"(first: row {bad_pose[0]})")


def write_frames(path: str | Path, df: pd.DataFrame, metadata: dict[str, Any]) -> None:
    """Validate and write ``frames.parquet`` atomically with ``metadata`` in the schema."""
    validate_frames(df, str(path))
    write_parquet(path, df, FRAME_SCHEMA, metadata)


def write_parquet(path: str | Path, df: pd.DataFrame, schema: pa.Schema, metadata: Mapping[str, Any]) -> None:
    """Write the ``schema`` columns of ``df`` atomically as zstd parquet, ``metadata`` (JSON) in the schema.

    pandas' own schema metadata is dropped: it embeds version strings, and the bytes must not depend on
    the installed pandas. Every manifest (frames, pairs) is written by this function."""
    df = df.loc[:, list(schema.names)].reset_index(drop=True)
    table = pa.Table.from_pandas(df, schema=schema, preserve_index=False)
    meta = {k: v for k, v in (table.schema.metadata or {}).items() if k != b"pandas"}
    meta[METADATA_KEY] = json.dumps(dict(metadata), sort_keys=True).encode()
    sink = pa.BufferOutputStream()
    pq.write_table(table.replace_schema_metadata(meta), sink, compression="zstd")
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def read_parquet(path: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A table written by :func:`write_parquet` and its metadata."""
    table = pq.read_table(path)
    return table.to_pandas(), json.loads((table.schema.metadata or {}).get(METADATA_KEY, b"{}"))


def read_frames(path: str | Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a manifest and its metadata."""
    path = Path(path)
    if not path.exists():
        raise ManifestError(f"{path}: no frame manifest here (run the extract stage first)")
    return read_parquet(path)


def pose_column(poses: np.ndarray) -> list[list[float]]:
    """(N,4,4) poses -> the ``T_world_cam`` column (row-major lists)."""
    return [list(map(float, p.reshape(16))) for p in np.asarray(poses, dtype=np.float64)]


def pose_matrix(value) -> np.ndarray:
    return np.asarray(value, dtype=np.float64).reshape(4, 4)


def fingerprint(root: str | Path, files: list[Path], content_files: list[Path] = ()) -> str:
    """A stable fingerprint of a raw tree: relative names and sizes of ``files`` plus the content
    of small index files (timestamps, tables). Independent of where the tree is mounted."""
    root = Path(root)
    h = hashlib.sha256()
    for f in sorted(files):
        h.update(f"{f.relative_to(root).as_posix()}:{f.stat().st_size}\n".encode())
    for f in sorted(content_files):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()
