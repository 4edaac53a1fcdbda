"""Easy/hard pair manifests (``data/pairs/<dataset>.parquet``): what the depth trainer reads.

PromptMono trains on pairs ``(I^h, I^e)`` (paper §3.2.1): the easy view ``I^e`` is a day-clear image,
the hard view ``I^h`` is either the same image translated into a challenging condition by a CycleGAN
(Eq. 4) or the easy image itself (identity). The pose network and the photometric loss use the easy
target and its easy neighbours (Eq. 7-8).

**Samples**: :func:`pipeline.data.samples.sample_rows` (day-clear train targets with both neighbours).

**Columns** (one row per sample; paths are the stage's ``--frames`` / ``--translated`` folders joined
with the manifest's relative image paths, i.e. repository-relative under DVC):

=========================  =======  ==========================================================
dataset, sequence          str
target_id, prev_id,        str      frame ids of the target and its source frames (t, t-1, t+1)
next_id
timestamp_us               int64    of the target
easy_target/prev/next      str      day-clear images
hard_<c>_target/prev/next  str      translated images for condition ``c`` in ``HARD_CONDITIONS``
                                    (null where the dataset has no such translation)
fx, fy, cx, cy             float64  intrinsics of the target image (pixel centres at integers)
width, height              int32
translation_prev_m/next_m  float64  ego translation norms to the neighbours (velocity supervision)
speed_mps                  float64
=========================  =======  ==========================================================

The parquet metadata (``promptmono``) records the hard-view distribution (normalised probabilities,
``identity`` means the hard view is the easy image), the sampler seed, the conditions present, the
input folders, the frame manifest's metadata and each condition's ``translated.json``. The trainer
draws hard views with :func:`balanced_views`, so conditions are uniformly distributed within a
minibatch (paper §4.2).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa

from pipeline.config import IDENTITY_VIEW, TARGET_CONDITIONS, PairsDatasetConfig
from pipeline.data.errors import DataError
from pipeline.data.manifest import read_parquet, write_parquet
from pipeline.data.samples import sample_rows

HARD_CONDITIONS = tuple(sorted(TARGET_CONDITIONS))  # ("night", "rain")
SLOTS = ("target", "prev", "next")
TRANSLATED_RECORD = "translated.json"  # written by pipeline.translation.translate
#: missing files named in an error message
SHOW = 5

PAIR_SCHEMA = pa.schema(
    [("dataset", pa.string()), ("sequence", pa.string()), ("target_id", pa.string()), ("prev_id", pa.string()),
     ("next_id", pa.string()), ("timestamp_us", pa.int64())]
    + [(f"easy_{s}", pa.string()) for s in SLOTS]
    + [(f"hard_{c}_{s}", pa.string()) for c in HARD_CONDITIONS for s in SLOTS]
    + [("fx", pa.float64()), ("fy", pa.float64()), ("cx", pa.float64()), ("cy", pa.float64()),
       ("width", pa.int32()), ("height", pa.int32()), ("translation_prev_m", pa.float64()),
       ("translation_next_m", pa.float64()), ("speed_mps", pa.float64())]
)
PAIR_COLUMNS = tuple(PAIR_SCHEMA.names)


class PairsError(DataError):
    """A pair manifest that cannot be built or read: names the file or id and what was expected."""


# --------------------------------------------------------------------------------------------------
# The hard-view draw
# --------------------------------------------------------------------------------------------------


def balanced_views(batch_size: int, probabilities: Mapping[str, float], rng: np.random.Generator) -> list[str]:
    """Hard views for one minibatch: ``floor(B p_k)`` of each view, the remainder drawn from ``p``, shuffled.

    With ``p`` uniform over {identity, night, rain} and B = 16 every batch holds 5 or 6 of each, rather
    than the 2..10 an independent draw per sample gives (paper §4.2: "uniformly distributed within a
    minibatch")."""
    names = sorted(probabilities)
    p = np.array([probabilities[n] for n in names], dtype=np.float64)
    p = p / p.sum()
    counts = np.floor(batch_size * p).astype(int)
    rest = batch_size - int(counts.sum())
    views = [n for n, c in zip(names, counts) for _ in range(c)]
    views += list(rng.choice(names, size=rest, p=p)) if rest else []
    return [str(v) for v in rng.permutation(np.array(views, dtype=object))]


# --------------------------------------------------------------------------------------------------
# Build, validate, write, read
# --------------------------------------------------------------------------------------------------


def _check_views(cfg: PairsDatasetConfig, dataset: str) -> list[str]:
    allowed = {IDENTITY_VIEW, *HARD_CONDITIONS}
    bad = sorted(set(cfg.hard_views) - allowed)
    if bad:
        raise PairsError(f"pairs.{dataset}.hard_views: unknown views {bad}; allowed {sorted(allowed)}")
    return cfg.conditions()


def _translated_record(folder: Path, dataset: str, condition: str) -> dict[str, Any]:
    path = folder / TRANSLATED_RECORD
    if not path.is_file():
        raise PairsError(f"{folder}: expected a translation folder with {TRANSLATED_RECORD} "
                         f"(run `promptmono gan translate --dataset {dataset} --target {condition}`), got none")
    record = json.loads(path.read_text())
    if record.get("dataset") != dataset or record.get("target") != condition:
        raise PairsError(f"{path}: expected dataset {dataset!r} target {condition!r}, got "
                         f"{record.get('dataset')!r} {record.get('target')!r}")
    return record


def _missing(paths: pd.Series) -> list[str]:
    return [p for p in paths.dropna().unique() if not Path(p).is_file()]


def build_pairs(
    df: pd.DataFrame,
    frames_dir: Path,
    translated_dir: Path,
    cfg: PairsDatasetConfig,
    dataset: str,
    seed: int,
    frames_meta: Mapping[str, Any] | None = None,
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The pair table of ``dataset`` and its metadata; :class:`PairsError` on any broken reference."""
    conditions = _check_views(cfg, dataset)
    samples = sample_rows(df[df["dataset"] == dataset])
    if samples.empty:
        raise PairsError(f"{frames_dir}: no {dataset} day-clear train targets with both neighbours (no samples)")
    by_id = df[df["dataset"] == dataset].set_index("frame_id")
    for col in ("prev_id", "next_id"):
        dangling = sorted(set(samples[col]) - set(by_id.index))
        if dangling:
            raise PairsError(f"{frames_dir}: {col} of {len(dangling)} samples names no frame, e.g. {dangling[:SHOW]}")
    bad_k = samples[(samples[["fx", "fy"]] <= 0).any(axis=1) | samples[["fx", "fy", "cx", "cy"]].isna().any(axis=1)]
    if len(bad_k):
        ids = bad_k["frame_id"].head(SHOW).tolist()
        raise PairsError(f"{frames_dir}: non-positive or missing intrinsics for targets {ids}")
    rel = {
        "target": samples["image"].to_numpy(),
        "prev": by_id.loc[samples["prev_id"], "image"].to_numpy(),
        "next": by_id.loc[samples["next_id"], "image"].to_numpy(),
    }
    out = pd.DataFrame({
        "dataset": samples["dataset"], "sequence": samples["sequence"], "target_id": samples["frame_id"],
        "prev_id": samples["prev_id"], "next_id": samples["next_id"], "timestamp_us": samples["timestamp_us"],
    })
    for s in SLOTS:
        out[f"easy_{s}"] = [(frames_dir / r).as_posix() for r in rel[s]]
    records = {}
    for c in HARD_CONDITIONS:
        folder = translated_dir / c
        if c in conditions:
            records[c] = _translated_record(folder, dataset, c)
        for s in SLOTS:
            out[f"hard_{c}_{s}"] = [(folder / r).as_posix() for r in rel[s]] if c in conditions else None
    for col in ("fx", "fy", "cx", "cy", "width", "height", "translation_prev_m", "translation_next_m", "speed_mps"):
        out[col] = samples[col].to_numpy()
    out = out.reset_index(drop=True)
    validate_pairs(out, conditions)
    meta = {
        "dataset": dataset,
        "samples": len(out),
        "conditions": conditions,
        "hard_views": cfg.probabilities(),
        "seed": seed,
        "frames_dir": frames_dir.as_posix(),
        "translated_dir": translated_dir.as_posix(),
        "frames_manifest": dict(frames_meta or {}),
        "translations": records,
    }
    return out, meta


def validate_pairs(pairs: pd.DataFrame, conditions: list[str]) -> None:
    """Every referenced image exists, ids are present, intrinsics positive; PairsError otherwise."""
    cols = [c for c in PAIR_COLUMNS if c not in pairs.columns]
    if cols:
        raise PairsError(f"pair table: missing columns {cols}")
    for col in ("target_id", "prev_id", "next_id", *(f"easy_{s}" for s in SLOTS)):
        if pairs[col].isna().any():
            raise PairsError(f"pair table: {col} is null in {int(pairs[col].isna().sum())} rows")
    if pairs["target_id"].duplicated().any():
        dup = pairs["target_id"][pairs["target_id"].duplicated()].head(SHOW).tolist()
        raise PairsError(f"pair table: duplicate target ids {dup}")
    if (pairs[["fx", "fy", "width", "height"]] <= 0).any().any():
        raise PairsError("pair table: intrinsics fx, fy and the image size must be positive")
    for view in ["easy", *(f"hard_{c}" for c in conditions)]:
        missing = sorted(set().union(*(_missing(pairs[f"{view}_{s}"]) for s in SLOTS)))
        if missing:
            raise PairsError(f"{view} images: {len(missing)} referenced files do not exist, e.g. {missing[:SHOW]}")


def write_pairs(path: str | Path, pairs: pd.DataFrame, metadata: Mapping[str, Any]) -> None:
    """Write ``pairs`` (validated by :func:`build_pairs`) atomically with ``metadata`` in the schema."""
    write_parquet(path, pairs, PAIR_SCHEMA, metadata)


def read_pairs(path: str | Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A pair manifest and its metadata (hard-view probabilities, seed, conditions, provenance)."""
    path = Path(path)
    if not path.is_file():
        raise PairsError(f"{path}: no pair manifest here (run `promptmono pairs` first)")
    return read_parquet(path)
