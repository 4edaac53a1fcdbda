"""Which frames of a run the extraction writes: the test frames and the train targets with their neighbours.

:func:`plan_run` applies the selection rules of :mod:`pipeline.data.robotcar.splits` to one run: test frames
from the community test list (RNW/STEPS timestamps, or ADDS indices through the ADDS mapping), from ADDS's
released test folder, or else every ``test_stride``-th frame of the test chunks; train candidates are the
frames of the train chunks that have a PNG and a pose and are not test frames, then the static filter and
the triplet rule pick the targets and neighbours. Runs in the main process.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.config import ConfigError, RobotCarExtractConfig
from pipeline.data.errors import DataError
from pipeline.data.robotcar import adds_release, splits
from pipeline.data.robotcar.inputs import STEREO_TIMESTAMPS, RunInputs
from pipeline.utils.hashing import sha256_file


@dataclass
class RunPlan:
    """One run's selection (:func:`plan_run`) and what the extraction records about it: drop counts, the GT
    source, the GT tasks (filled by :func:`pipeline.data.robotcar.gt_tasks.plan_gt`, keyed by line index or
    ADDS index) and the external files read (fingerprinted in the manifest metadata)."""

    run: RunInputs
    test: list[splits.SelectedFrame]
    train: splits.TrainSelection
    candidates: np.ndarray  # train candidates (before the static filter)
    step: np.ndarray
    png_absent: int
    no_pose: int
    gt_source: str  # "built" | "released"
    gt_tasks: dict[int, tuple] = field(default_factory=dict)
    scans_absent: int = 0
    external: dict[str, str] = field(default_factory=dict)  # sha256 of test list / mapping files
    gt_files: list[Path] = field(default_factory=list)
    lms_files: list[Path] = field(default_factory=list)
    released: list[adds_release.ReleasedFrame] = field(default_factory=list)  # ADDS's released test frames
    unmapped: dict = field(default_factory=dict)  # ADDS list names the mapping lacks (adds_unmapped: skip)

    @property
    def test_count(self) -> int:
        return len(self.test) + len(self.released)

    @property
    def gt_kind(self) -> str:
        return "gt_released" if self.gt_source == "released" else "gt_build"


def _test_frames(run: RunInputs, cfg: RobotCarExtractConfig) -> tuple[list[splits.SelectedFrame], dict[str, str]]:
    """Test rows of a run: from the community list if configured, else strided test chunks."""
    index_of = {int(t): i for i, t in enumerate(run.timestamps)}
    external: dict[str, str] = {}
    if run.name not in cfg.test_list:
        in_chunks = np.flatnonzero(np.isin(run.chunks, cfg.test_chunks))
        picked = splits.strided_test_indices(in_chunks, cfg.test_stride)
        frames = [splits.SelectedFrame(int(i), splits.SPLIT_TEST, splits.ROLE_TARGET) for i in picked]
        return [f for f in frames if run.png_present[f.index]], external
    list_path = Path(cfg.test_list[run.name])
    if cfg.test_list_format == "rnw":
        wanted = [(t, None) for t in splits.read_rnw_test_list(list_path)]
    else:
        if run.name not in cfg.adds_mapping:
            raise ConfigError(
                f"extract.robotcar.adds_mapping: expected a mapping file for run {run.name} "
                f"(test_list_format is 'adds')"
            )
        map_path = Path(cfg.adds_mapping[run.name])
        mapping = splits.read_adds_mapping(map_path)
        external[str(map_path)] = sha256_file(map_path)
        names = splits.read_adds_test_list(list_path)
        unmapped = [idx for idx in names if idx not in mapping]
        if unmapped and cfg.adds_unmapped == "error":
            raise DataError(unmapped_message(map_path, list_path, names, unmapped))
        wanted = [(mapping[idx], idx) for idx in names if idx in mapping]
        if unmapped:
            external["unmapped"] = unmapped_summary(names, unmapped)  # popped by plan_run
    external[str(list_path)] = sha256_file(list_path)
    frames = []
    for t, adds_index in wanted:
        if t not in index_of:
            raise DataError(
                f"{list_path}: expected test frame {t} in {run.folder / STEREO_TIMESTAMPS}, got no such frame"
            )
        i = index_of[t]
        if not run.png_present[i]:
            raise DataError(f"{run.png(i)}: expected the PNG of listed test frame {t}, got no such file")
        frames.append(splits.SelectedFrame(i, splits.SPLIT_TEST, splits.ROLE_TARGET, adds_index=adds_index))
    frames.sort(key=lambda f: f.index)
    return frames, external


#: ADDS names of the mapped traversals start with this; others carry a 4-digit prefix (docs/reference/datasets.md §1.3)
ADDS_MAPPED_PREFIX = "0000"


def unmapped_summary(names: list[str], unmapped: list[str]) -> dict:
    """``{listed, unmapped, prefixes: {prefix: count}, first: [...]}`` of an ADDS list's unmappable names."""
    prefixes: dict[str, int] = {}
    for idx in unmapped:
        prefixes[idx[:4]] = prefixes.get(idx[:4], 0) + 1
    return {"listed": len(names), "unmapped": len(unmapped), "prefixes": dict(sorted(prefixes.items())),
            "first": unmapped[:3]}


def unmapped_message(map_path: Path, list_path: Path, names: list[str], unmapped: list[str]) -> str:
    """One line: how many names of the list the mapping lacks, by prefix, and the two ways on."""
    info = unmapped_summary(names, unmapped)
    by_prefix = ", ".join(f"{p}... {n}" for p, n in info["prefixes"].items())
    return (f"{map_path}: expected every ADDS index of {list_path} ({info['listed']} names), got {info['unmapped']} "
            f"not in the mapping (by prefix: {by_prefix}; first: {', '.join(info['first'])}); names not starting "
            f"{ADDS_MAPPED_PREFIX} look like frames of other traversals (an assumption, docs/real_data.md): score "
            "ADDS's released test images instead (extract.robotcar.adds_release) or set "
            f"extract.robotcar.adds_unmapped=skip to score the {info['listed'] - info['unmapped']} mapped frames")


def plan_run(run: RunInputs, cfg: RobotCarExtractConfig, excluded: frozenset[int] = frozenset()) -> RunPlan:
    """Train and test rows of one run; ``excluded`` line indices (skipped corrupt PNGs) are left out."""
    # chunks are numbered 1..N per traversal and stereo.timestamps lists every frame of every chunk
    # (downloaded or not): a configured chunk beyond the last is a typo that would leave a split empty
    present = {int(c) for c in np.unique(run.chunks)}
    own_test = run.name not in cfg.test_list and run.name not in cfg.adds_release
    wanted = set(cfg.train_chunks) | (set(cfg.test_chunks) if own_test else set())
    beyond = sorted(c for c in wanted if c > max(present, default=0))
    if beyond:
        raise DataError(f"{run.folder / STEREO_TIMESTAMPS}: expected chunks {beyond} "
                        f"(extract.robotcar.train_chunks / test_chunks), got only chunks {sorted(present)}; "
                        "fix the chunk lists")
    released: list[adds_release.ReleasedFrame] = []
    if run.name in cfg.adds_release:
        names = None
        if run.name in cfg.test_list:
            if cfg.test_list_format != "adds":
                raise ConfigError(f"extract.robotcar.test_list: run {run.name} reads ADDS's released test set "
                                  "(adds_release), so its list must be an ADDS val_files.txt (test_list_format: adds)")
            names = splits.read_adds_test_list(cfg.test_list[run.name])
        released = adds_release.list_released(run.name, cfg.adds_release[run.name], names)
        test, external = [], {}
    else:
        test, external = _test_frames(run, cfg)
    unmapped = external.pop("unmapped", {})
    test = [f for f in test if f.index not in excluded]
    in_train_chunks = np.isin(run.chunks, cfg.train_chunks)
    test_idx = np.array([f.index for f in test], dtype=np.int64)
    is_test = np.zeros(len(run.timestamps), dtype=bool)
    is_test[test_idx] = True
    usable = in_train_chunks & run.png_present & ~is_test
    no_pose = int((usable & ~run.has_pose).sum())
    cand_mask = usable & run.has_pose
    cand_mask[list(excluded)] = False
    candidates = np.flatnonzero(cand_mask)
    step = splits.step_translations(run.t_world_cam[:, :3, 3])
    train = splits.select_train(candidates, step, cfg.static_threshold_m)
    in_chunks = np.isin(run.chunks, tuple(cfg.train_chunks) + tuple(cfg.test_chunks))
    png_absent = int((in_chunks & ~run.png_present).sum())
    gt_source = "released" if run.name in cfg.released_gt or released else "built"
    return RunPlan(run, test, train, candidates, step, png_absent, no_pose, gt_source, external=external,
                   released=released, unmapped=unmapped)
