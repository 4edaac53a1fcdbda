"""Which RobotCar frames become train targets, train neighbours and test frames (docs/reference/datasets.md §1.1-1.3).

Pure functions over the frame index of one run: ``index`` below is the 0-based line number of a frame in
``<run>/stereo.timestamps`` (docs/reference/raw_formats.md §A2), which is also the order of the frames in time.

Training (docs/reference/datasets.md §1.2):

* candidates: frames of ``train_chunks`` whose PNG exists, that have a pose, and that are not test frames;
* **static frames are dropped**: frame i is static when the translation from frame i to frame i + 1 (the
  next line of ``stereo.timestamps``, whatever its chunk) is ``<= static_threshold_m`` (ADDS keeps frames
  whose inter-frame pose change is > 0.1 m). The last frame of a run, or a frame whose successor has no
  pose, uses the translation from its predecessor instead;
* the remaining frames are cut into **continuous runs**: maximal sets of frames on consecutive lines of
  ``stereo.timestamps``. Anything that removes a frame (a dropped static frame, a PNG that was not
  downloaded, a corrupt file skipped, a frame without a pose, a test frame) breaks the run, so the kept
  frames on each side of it are **separate sequences** and no triplet spans the gap (like the ``-----``
  separated runs of the RNW/STEPS lists; unlike ADDS, whose renumbering makes index +-1 jump over dropped
  frames);
* in a sequence of length L >= 3, frames 1 .. L-2 are **targets** (both neighbours present, RNW's rule);
  frames 0 and L-1 are rows with ``role = neighbour`` so every ``prev_id`` / ``next_id`` of the manifest
  resolves. Sequences shorter than 3 frames contain no target and are left out ("isolated" frames).

Test (docs/reference/datasets.md §1.3): the frames of a community list when one is configured for the run (RNW/STEPS:
one raw timestamp per line; ADDS: ``<folder>/<10-digit index>`` lines plus an index -> timestamp mapping
file, see :func:`read_adds_mapping`), else every ``test_stride``-th line of ``stereo.timestamps`` within
``test_chunks`` (counting from the first test-chunk line; frames whose PNG is absent are then skipped).
Test rows have no neighbours (evaluation uses the target frame only, docs/reference/datasets.md §1.7).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.data.errors import DataError

ROLE_TARGET = "target"
ROLE_NEIGHBOUR = "neighbour"
SPLIT_TRAIN = "train"
SPLIT_TEST = "test"
#: A train sequence needs a previous and a next frame around each target.
MIN_SEQUENCE_LENGTH = 3
#: ADDS names frames by a zero-padded 10-digit index (docs/reference/datasets.md §1.3: ``day_val_451/0000030525``).
ADDS_INDEX_DIGITS = 10

_INTEGER = re.compile(r"^\d+$")
_ADDS_LINE = re.compile(r"^([^/\s]+)/(\d{%d})$" % ADDS_INDEX_DIGITS)
_ADDS_INDEX = re.compile(r"^\d{%d}$" % ADDS_INDEX_DIGITS)
#: The timestamp field of a mapping line: a bare integer, or a path whose file stem is the integer.
_TIMESTAMP_FIELD = re.compile(r"^(?:.*/)?(\d+)(?:\.png)?$")


@dataclass(frozen=True)
class SelectedFrame:
    """One manifest row of a run, in terms of ``stereo.timestamps`` line indices."""

    index: int
    split: str
    role: str
    prev: int | None = None
    next: int | None = None
    adds_index: str | None = None  # the ADDS frame name, when the test list is in ADDS format


@dataclass(frozen=True)
class TrainSelection:
    frames: tuple[SelectedFrame, ...]
    static: int  # candidates dropped as static
    isolated: int  # kept frames left out because their continuous run is shorter than 3 frames
    sequences: int  # continuous runs that contribute targets


def step_translations(positions: np.ndarray) -> np.ndarray:
    """``(N, 3)`` positions (NaN where unknown) -> ``(N,)`` translation to the next frame, NaN if unknown.

    Frames whose next translation is unknown (the last one, or the next has no pose) fall back to the
    translation from the previous frame (module docstring).
    """
    p = np.asarray(positions, dtype=np.float64)
    step = np.full(len(p), np.nan)
    if len(p) < 2:
        return step
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    step[:-1] = d
    fallback = np.isnan(step)
    step[1:][fallback[1:]] = d[fallback[1:]]
    return step


def static_mask(step: np.ndarray, threshold_m: float) -> np.ndarray:
    """True where the frame moves ``<= threshold_m`` to its next frame (unknown motion is not static)."""
    step = np.asarray(step, dtype=np.float64)
    return np.isfinite(step) & (step <= threshold_m)


def continuous_runs(indices: np.ndarray) -> list[np.ndarray]:
    """Split sorted unique line indices into maximal runs of consecutive integers."""
    idx = np.asarray(indices, dtype=np.int64)
    if idx.size == 0:
        return []
    if np.any(np.diff(idx) <= 0):
        raise ValueError("expected strictly ascending frame indices")
    cuts = np.flatnonzero(np.diff(idx) != 1) + 1
    return np.split(idx, cuts)


def sequence_frames(kept: np.ndarray) -> tuple[list[SelectedFrame], int, int]:
    """Train rows of kept frames: ``(frames, isolated, sequences)`` (module docstring rules)."""
    frames: list[SelectedFrame] = []
    isolated = sequences = 0
    for run in continuous_runs(kept):
        if len(run) < MIN_SEQUENCE_LENGTH:
            isolated += len(run)
            continue
        sequences += 1
        last = len(run) - 1
        for k, i in enumerate(run):
            role = ROLE_TARGET if 0 < k < last else ROLE_NEIGHBOUR
            prev = int(run[k - 1]) if k > 0 else None
            nxt = int(run[k + 1]) if k < last else None
            frames.append(SelectedFrame(int(i), SPLIT_TRAIN, role, prev, nxt))
    return frames, isolated, sequences


def select_train(candidates: np.ndarray, step: np.ndarray, threshold_m: float) -> TrainSelection:
    """Drop static candidates, then build sequences. ``step`` is :func:`step_translations` of all frames."""
    cand = np.asarray(candidates, dtype=np.int64)
    static = static_mask(step[cand], threshold_m) if cand.size else np.zeros(0, dtype=bool)
    frames, isolated, sequences = sequence_frames(cand[~static])
    return TrainSelection(tuple(frames), int(static.sum()), isolated, sequences)


def strided_test_indices(chunk_indices: np.ndarray, stride: int) -> np.ndarray:
    """Every ``stride``-th of the (sorted) test-chunk line indices, starting with the first."""
    if stride < 1:
        raise ValueError(f"expected test_stride >= 1, got {stride}")
    return np.asarray(chunk_indices, dtype=np.int64)[::stride]


# ---------------------------------------------------------------------------------------------------------
# Community test lists (docs/reference/datasets.md §1.3)
# ---------------------------------------------------------------------------------------------------------


def _lines(path: Path) -> list[tuple[int, str]]:
    """(1-based line number, stripped text) of the non-empty lines of a text file."""
    try:
        text = path.read_text(encoding="ascii")
    except FileNotFoundError:
        raise DataError(f"{path}: expected a test list / mapping file, got no such file") from None
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: expected ASCII text, got a non-ASCII byte at {exc.start}") from None
    return [(n + 1, s.strip()) for n, s in enumerate(text.splitlines()) if s.strip()]


def read_rnw_test_list(path: str | Path) -> list[int]:
    """RNW/STEPS ``test_split.txt``: one raw µs timestamp per line (e.g. ``1418757162925551``).

    Blank lines are ignored; anything else that is not a single integer raises ``DataError``; duplicates
    raise too (a frame cannot be tested twice).
    """
    path = Path(path)
    out: list[int] = []
    for n, s in _lines(path):
        if not _INTEGER.match(s):
            raise DataError(f"{path}: expected one integer timestamp on line {n}, got {s!r}")
        out.append(int(s))
    _check_unique(out, path)
    return out


def read_adds_test_list(path: str | Path) -> list[str]:
    """ADDS ``val_files.txt``: ``<folder>/<10-digit index>`` per line (e.g. ``night_val_411/0000029783``).

    Returns the 10-digit index strings in file order (the folder name is not needed to find the frame).
    """
    path = Path(path)
    out: list[str] = []
    for n, s in _lines(path):
        m = _ADDS_LINE.match(s)
        if m is None:
            raise DataError(f"{path}: expected '<folder>/<{ADDS_INDEX_DIGITS}-digit index>' on line {n}, got {s!r}")
        out.append(m.group(2))
    _check_unique(out, path)
    return out


def read_adds_mapping(path: str | Path) -> dict[str, int]:
    """ADDS index -> raw timestamp mapping (``1209_all_files.txt`` / ``1216_all_files.txt``).

    The files are only on Baidu BOS (docs/reference/datasets.md §1.2, §1.8) and their layout is not documented, so this
    parser **assumes**: one frame per non-empty line, exactly two whitespace-separated fields, one of them
    the ADDS index (exactly 10 digits) and the other the raw timestamp, written either as a bare integer
    or as a path whose file name is ``<timestamp>`` or ``<timestamp>.png`` (e.g.
    ``0000000315 2014-12-09-13-21-02/stereo/left/1418132440671264.png``); the fields may come in either
    order. Ambiguous lines (both or neither field a 10-digit index), duplicate indices, or other content
    raise ``DataError`` naming the line.
    """
    path = Path(path)
    out: dict[str, int] = {}
    for n, s in _lines(path):
        fields = s.split()
        if len(fields) != 2:
            raise DataError(f"{path}: expected '<10-digit index> <timestamp or path>' on line {n}, got {s!r}")
        is_index = [bool(_ADDS_INDEX.match(f)) for f in fields]
        if is_index[0] == is_index[1]:
            # Two 10-digit fields cannot be told apart; a 16-digit timestamp is never 10 digits.
            raise DataError(f"{path}: expected exactly one {ADDS_INDEX_DIGITS}-digit index on line {n}, got {s!r}")
        index, other = (fields[0], fields[1]) if is_index[0] else (fields[1], fields[0])
        m = _TIMESTAMP_FIELD.match(other)
        if m is None:
            raise DataError(f"{path}: expected a timestamp (or .../<timestamp>.png) on line {n}, got {other!r}")
        if index in out:
            raise DataError(f"{path}: expected each index once, got {index} again on line {n}")
        out[index] = int(m.group(1))
    if not out:
        raise DataError(f"{path}: expected index/timestamp lines, got an empty file")
    return out


def _check_unique(values: list, path: Path) -> None:
    seen: set = set()
    for v in values:
        if v in seen:
            raise DataError(f"{path}: expected each frame once, got {v} twice")
        seen.add(v)
