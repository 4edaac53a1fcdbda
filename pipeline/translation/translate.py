"""Apply a day -> target generator (Eq. 4: ``I^{d->x} = G^{d->x}(I^d)``) to manifests and folders.

* :func:`translate_frames`: every day-clear train frame a training sample needs (targets and their
  neighbours, :func:`pipeline.data.pairs.frames_to_translate`) at network size (the manifest's images
  are already at it), written under ``out`` with the **same relative paths** as in the frames folder,
  plus ``translated.json``.
* :func:`copy_precomputed`: the same output from already-translated images
  (``translation.source: precomputed``; ``<precomputed_dir>/<dataset>/<target>/<image path>``, resized
  to network size with ``INTER_AREA`` when needed), e.g. md4all's released ForkGAN images.
* :func:`translate_test_frames`: the **test** targets of one challenging condition translated back to day
  with the GAN's other generator (``G_B``: target -> day), for Table 1's "Monodepth2 + CycleGAN" row
  (paper §4.3: a day-trained model tested on night images translated to day). Written under
  ``data/translated/test-time/<dataset>/<target>`` with the frames' relative paths; read by ``evaluate``
  only with ``eval.test_time_translation: true``.
* :func:`translate_day_test_frames`: the **day-clear test** targets translated to the target condition with
  ``G_A`` (day -> target), the same generator as the training translations, written under
  ``data/translated/day-test/<dataset>/<target>``; ``evaluate`` scores them against the day frames' own GT
  with ``eval.translated_day_test: true`` (the transfer gap: translated night beside rendered night).
* :func:`translate_folder`: any folder of PNG/JPEG images with any generator checkpoint.

Inference is deterministic: ``torch.inference_mode``, no randomness, images in a fixed (sorted) order,
fixed encoder settings (:mod:`.images`). Batches group images of one size; instance norm is per image,
so the batch size changes only the float summation order inside the convolutions (at most one
intensity level on rare pixels), which is why ``translation.translate_batch_size`` is a tracked param of
the translate stage. Sizes that are not multiples of 4 are reflect-padded and cropped back.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import cv2
import numpy as np
import pandas as pd
import torch
from torch import nn

from pipeline.config import SOURCE_CONDITION
from pipeline.data.errors import DataError
from pipeline.data.images import read_rgb
from pipeline.data.samples import frames_to_translate
from pipeline.models.cyclegan import SIZE_MULTIPLE, load_generator
from pipeline.translation.images import IMAGE_SUFFIXES, encode_rgb, pad_to_multiple, to_tensor, to_uint8
from pipeline.utils.atomic import atomic_directory, atomic_write_text
from pipeline.utils.hashing import sha256_file

RECORD_FILE = "translated.json"
#: files listed by name in the error for missing precomputed images
SHOW_MISSING = 5


@torch.inference_mode()
def translate_batch(net: nn.Module, images: Sequence[np.ndarray], device: torch.device) -> list[np.ndarray]:
    """Translate RGB uint8 images of one size in one generator call."""
    x, (h, w) = pad_to_multiple(to_tensor(np.stack(images)).to(device), SIZE_MULTIPLE)  # (B, 3, H', W')
    return list(to_uint8(net(x)[..., :h, :w]))


def _batches(items: Iterable, key: Callable, batch_size: int) -> Iterable[list]:
    """Consecutive runs of ``items`` with equal ``key`` (e.g. image size), cut into ``batch_size`` pieces."""
    batch: list = []
    for item in items:
        if batch and (len(batch) == batch_size or key(batch[-1]) != key(item)):
            yield batch
            batch = []
        batch.append(item)
    if batch:
        yield batch


def _run(
    net: nn.Module, jobs: list[tuple[Path, Path]], batch_size: int, device: torch.device, progress: Callable
) -> int:
    """Translate ``(source, destination)`` jobs; returns the number of images written."""
    loaded = ((src, dst, read_rgb(src)) for src, dst in jobs)  # streamed: real datasets do not fit in memory
    done = 0
    for batch in _batches(loaded, lambda j: j[2].shape, max(1, batch_size)):
        for (_, dst, _), image in zip(batch, translate_batch(net, [j[2] for j in batch], device)):
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(encode_rgb(image, dst.suffix))
        done += len(batch)
        progress(done, len(jobs))
    return done


def _needed(df: pd.DataFrame, frames_dir: Path) -> pd.DataFrame:
    rows = frames_to_translate(df)
    if rows.empty:
        raise DataError(f"{frames_dir}: no day-clear train samples to translate")
    return rows


def translate_frames(
    checkpoint: Path,
    frames_dir: Path,
    df: pd.DataFrame,
    out: Path,
    record: dict,
    batch_size: int = 4,
    device: str = "cpu",
    progress: Callable[[int, int], None] = lambda *_: None,
) -> dict:
    """Translate the frames the samples of ``df`` need into ``out`` (replaced atomically)."""
    rows = _needed(df, frames_dir)
    return _translate_rows(checkpoint, frames_dir, rows, out, record | {"source": "train"}, batch_size, device,
                           progress)


def _translate_rows(checkpoint: Path, frames_dir: Path, rows: pd.DataFrame, out: Path, record: dict,
                    batch_size: int, device: str, progress: Callable[[int, int], None],
                    listed: Optional[list[str]] = None) -> dict:
    """Translate ``rows["image"]`` of ``frames_dir`` with ``checkpoint`` into ``out`` (replaced atomically),
    with ``translated.json`` = ``record`` + the checkpoint, the generator and the count (+ ``frame_ids`` =
    ``listed``, kept out of the returned summary). The summary adds the timings."""
    net = load_generator(checkpoint).to(torch.device(device))
    t0 = time.perf_counter()
    with atomic_directory(out) as tmp:
        jobs = [(frames_dir / rel, tmp / rel) for rel in rows["image"]]
        n = _run(net, jobs, batch_size, torch.device(device), progress)
        rec = record | {
            "checkpoint_sha256": sha256_file(checkpoint),
            "generator": {"ngf": net.ngf, "n_blocks": net.n_blocks},
            "images": n,
        }
        written = rec | ({"frame_ids": listed} if listed is not None else {})
        atomic_write_text(tmp / RECORD_FILE, json.dumps(written, indent=2, sort_keys=True) + "\n")
    seconds = time.perf_counter() - t0
    return rec | {"seconds": round(seconds, 2), "images_per_second": round(n / max(seconds, 1e-9), 2)}


def test_targets(df: pd.DataFrame, condition: str) -> pd.DataFrame:
    """The test targets of ``condition`` (what ``evaluate`` scores), sorted by image path."""
    rows = df[(df["split"] == "test") & (df["role"] == "target") & (df["condition"] == condition)]
    return rows.sort_values("image").reset_index(drop=True)


def translate_test_frames(
    checkpoint: Path,
    frames_dir: Path,
    df: pd.DataFrame,
    condition: str,
    out: Path,
    record: dict,
    batch_size: int = 4,
    device: str = "cpu",
    progress: Callable[[int, int], None] = lambda *_: None,
) -> dict:
    """Translate the test targets of ``condition`` with ``checkpoint`` (a target -> day generator) into ``out``.

    Same relative paths as in ``frames_dir``, plus ``translated.json`` listing the frame ids; ``out`` is
    replaced atomically. DataError when the manifest has no test target of ``condition``."""
    rows = test_targets(df, condition)
    if rows.empty:
        raise DataError(f"{frames_dir}: no test targets of condition {condition!r} to translate to day")
    return _translate_rows(checkpoint, frames_dir, rows, out, record | {"source": "test", "direction": "to-day"},
                           batch_size, device, progress, listed=[str(f) for f in rows["frame_id"]])


def translate_day_test_frames(
    checkpoint: Path,
    frames_dir: Path,
    df: pd.DataFrame,
    out: Path,
    record: dict,
    batch_size: int = 4,
    device: str = "cpu",
    progress: Callable[[int, int], None] = lambda *_: None,
) -> dict:
    """Translate the day-clear test targets with ``checkpoint`` (a day -> target generator) into ``out``.

    Same relative paths as in ``frames_dir`` (a translated image is found from its day frame's image path),
    plus ``translated.json`` listing the frame ids; ``out`` is replaced atomically. DataError when the
    manifest has no day-clear test target."""
    rows = test_targets(df, SOURCE_CONDITION)
    if rows.empty:
        raise DataError(f"{frames_dir}: no {SOURCE_CONDITION} test targets to translate")
    return _translate_rows(checkpoint, frames_dir, rows, out,
                           record | {"source": "day-test", "direction": "to-target"}, batch_size, device, progress,
                           listed=[str(f) for f in rows["frame_id"]])


def record_unavailable(out: Path, record: dict, reason: str) -> dict:
    """An (empty) output folder whose ``translated.json`` says why there are no translations."""
    with atomic_directory(out) as tmp:
        rec = record | {"source": "unavailable", "reason": reason, "images": 0}
        atomic_write_text(tmp / RECORD_FILE, json.dumps(rec, indent=2, sort_keys=True) + "\n")
    return rec


def copy_precomputed(
    source_dir: Path, frames_dir: Path, df: pd.DataFrame, out: Path, record: dict
) -> dict:
    """Take already-translated images from ``source_dir`` (same relative paths as the manifest's)."""
    rows = _needed(df, frames_dir)
    missing = [rel for rel in rows["image"] if not (source_dir / rel).is_file()]
    if missing:
        raise DataError(
            f"{source_dir}: expected precomputed translations at the manifest's image paths; "
            f"{len(missing)} of {len(rows)} missing, e.g. {missing[:SHOW_MISSING]}"
        )
    t0 = time.perf_counter()
    with atomic_directory(out) as tmp:
        for rel, w, h in zip(rows["image"], rows["width"], rows["height"]):
            image = read_rgb(source_dir / rel)
            if image.shape[:2] != (h, w):
                image = cv2.resize(image, (int(w), int(h)), interpolation=cv2.INTER_AREA)
            dst = tmp / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(encode_rgb(image, dst.suffix))
        rec = record | {"source": "precomputed", "precomputed_dir": str(source_dir), "images": len(rows)}
        atomic_write_text(tmp / RECORD_FILE, json.dumps(rec, indent=2, sort_keys=True) + "\n")
    return rec | {"seconds": round(time.perf_counter() - t0, 2)}


def list_images(folder: Path) -> list[Path]:
    """Image files under ``folder`` (recursive, sorted by relative path)."""
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def translate_folder(
    checkpoint: Path,
    input_dir: Path,
    output_dir: Path,
    batch_size: int = 4,
    device: str = "cpu",
    progress: Callable[[int, int], None] = lambda *_: None,
) -> dict:
    """Translate every image under ``input_dir`` into ``output_dir`` (same relative paths, same formats)."""
    if not input_dir.is_dir():
        raise DataError(f"{input_dir}: expected a folder of images, got no folder")
    paths = list_images(input_dir)
    if not paths:
        raise DataError(f"{input_dir}: expected PNG/JPEG images ({', '.join(IMAGE_SUFFIXES)}), found none")
    if output_dir.resolve() == input_dir.resolve():
        raise DataError(f"{output_dir}: the output folder must differ from the input folder")
    net = load_generator(checkpoint).to(torch.device(device))
    t0 = time.perf_counter()
    with atomic_directory(output_dir) as tmp:
        jobs = [(p, tmp / p.relative_to(input_dir)) for p in paths]
        n = _run(net, jobs, batch_size, torch.device(device), progress)
    seconds = time.perf_counter() - t0
    return {"images": n, "generator": {"ngf": net.ngf, "n_blocks": net.n_blocks}, "seconds": round(seconds, 2),
            "images_per_second": round(n / max(seconds, 1e-9), 2)}
