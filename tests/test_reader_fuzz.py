"""Mutated raw files of the tiny world: a clean error or an honest success, never a traceback.

Seeded draws of (file, mutation) over a RobotCar run and the nuScenes tree: truncation, zero length, bit
flips, a deleted row of a text table, a NaN in a numeric field. Extraction (``skip_corrupt`` on and off)
must either raise a one-line :class:`DataError` that names a file, or succeed; a success must not hide the
damage: the manifest's poses and intrinsics are finite, and a damaged image (truncated, emptied, or a
bit-flipped PNG, whose CRCs catch it) is never in the manifest: with ``skip_corrupt`` it is listed in the
summary's skipped files instead. Each case restores the file afterwards, so one copy serves them all.
"""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import NuScenesExtractConfig, RobotCarExtractConfig
from pipeline.data.errors import DataError
from pipeline.data.manifest import read_frames
from pipeline.data.nuscenes import extract as ns_extract
from pipeline.data.robotcar import extract as rc_extract

DAY = "2014-12-09-13-21-02"
MUTATIONS = ("truncate", "zero", "flip", "delete_row", "nan_field")
CASES_PER_DATASET = 14


def _mutate(path: Path, kind: str, rng: random.Random) -> bool:
    """Apply ``kind`` to ``path``; False when it does not apply to this kind of file."""
    data = path.read_bytes()
    text = path.suffix in (".csv", ".timestamps", ".json", ".txt")
    if kind == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "zero":
        path.write_bytes(b"")
    elif kind == "flip":
        if len(data) < 64:
            return False
        buf = bytearray(data)
        for _ in range(8):
            i = rng.randrange(len(buf) // 4, len(buf))
            buf[i] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(buf))
    elif kind == "delete_row":
        if not text or path.suffix == ".json":
            return False
        lines = data.decode().splitlines(keepends=True)
        if len(lines) < 3:
            return False
        del lines[rng.randrange(1, len(lines))]
        path.write_text("".join(lines))
    elif kind == "nan_field":
        if path.suffix == ".csv":
            lines = data.decode().splitlines(keepends=True)
            row = rng.randrange(1, len(lines))
            cells = lines[row].rstrip("\n").split(",")
            numeric = [i for i, c in enumerate(cells) if _is_float(c)]
            if not numeric:
                return False
            cells[rng.choice(numeric)] = "nan"
            lines[row] = ",".join(cells) + "\n"
            path.write_text("".join(lines))
        elif path.suffix == ".json":
            records = json.loads(data)
            if not isinstance(records, list) or not records:
                return False
            record = rng.choice(records)
            fields = [k for k, v in record.items() if isinstance(v, list) and v and isinstance(v[0], (int, float))]
            if not fields:
                return False
            record[rng.choice(fields)][0] = float("nan")
            path.write_text(json.dumps(records))
        elif path.suffix == ".bin":
            floats = np.frombuffer(data, dtype=np.float32).copy()
            floats[rng.randrange(len(floats))] = np.nan
            path.write_bytes(floats.tobytes())
        else:
            return False
    return True


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return "." in text or "e" in text.lower()


def _damaged_image(path: Path, kind: str) -> bool:
    """Damage no reader may let through: a truncated or empty camera image, or one of its PNGs with flipped
    bits (CRC). (nuScenes map masks are not read by extraction: the devkit only checks they exist.)"""
    if path.suffix not in (".png", ".jpg") or "maps" in path.parts:
        return False
    return kind in ("truncate", "zero") or (kind == "flip" and path.suffix == ".png")


def _cases(files: list[Path], seed: int) -> list[tuple[Path, str]]:
    rng = random.Random(seed)
    by_kind: dict[str, list[Path]] = {}
    for f in files:
        by_kind.setdefault(f.suffix or f.name, []).append(f)
    cases = []
    kinds = sorted(by_kind)
    for i in range(CASES_PER_DATASET):  # every file kind in turn, a random file and mutation of it
        group = by_kind[kinds[i % len(kinds)]]
        cases.append((rng.choice(group), MUTATIONS[rng.randrange(len(MUTATIONS))]))
    return cases


def _check(root: Path, path: Path, kind: str, run, tmp_path: Path, seed: int) -> str:
    original = path.read_bytes()
    try:
        if not _mutate(path, kind, random.Random(seed)):
            return "n/a"
        outcomes = []
        for skip in (False, True):
            out = tmp_path / f"out-{seed}-{skip}"
            try:
                summary = run(out, skip)
            except DataError as e:
                message = str(e)
                assert "\n" not in message, message
                assert message.startswith("/") and ": expected" in message, message
                assert not out.exists(), "a refused extraction left its output"
                outcomes.append("refused")
                continue
            frames, _ = read_frames(out / "frames.parquet")
            for column in ("fx", "fy", "cx", "cy"):
                assert np.isfinite(frames[column].to_numpy(float)).all(), (path, kind, column)
            poses = np.stack([np.asarray(t, float) for t in frames["T_world_cam"] if t is not None])
            assert np.isfinite(poses).all(), (path, kind, "T_world_cam")
            skipped = {str(s["file"]) for s in summary.get("skipped", [])}
            named = any(str(path).endswith(s) or s.endswith(str(path.relative_to(root))) for s in skipped)
            if _damaged_image(path, kind):
                assert skip and named, (path, kind, "a damaged image went into the manifest")
            outcomes.append("skipped" if named else "ok")
            shutil.rmtree(out)
        return "/".join(outcomes)
    finally:
        path.write_bytes(original)


@pytest.fixture(scope="module")
def robotcar_root(tiny_tree, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fuzz_rc") / "robotcar"
    src = tiny_tree / "robotcar"
    for name in ("models", "extrinsics"):
        shutil.copytree(src / name, root / name)
    shutil.copytree(src / DAY, root / DAY, ignore=shutil.ignore_patterns("synthetic_gt"))
    return root


@pytest.fixture(scope="module")
def nuscenes_root(tiny_tree, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fuzz_ns") / "nuscenes"
    shutil.copytree(tiny_tree / "nuscenes", root, ignore=shutil.ignore_patterns("synthetic_gt"))
    return root


def test_robotcar_mutations_are_refused_or_survived_honestly(robotcar_root, tmp_path):
    cfg = RobotCarExtractConfig(runs={DAY: "day-clear"})
    files = sorted(p for p in (robotcar_root / DAY).rglob("*") if p.is_file())

    def run(out, skip):
        return rc_extract.run_extract(cfg, robotcar_root, "M", out, workers=1, skip_corrupt=skip, progress=False)

    results = {f"{p.relative_to(robotcar_root)} {k}": _check(robotcar_root, p, k, run, tmp_path, i)
               for i, (p, k) in enumerate(_cases(files, seed=0))}
    assert sum(v != "n/a" for v in results.values()) >= CASES_PER_DATASET // 2, results
    assert any("refused" in v for v in results.values()), results


def test_nuscenes_mutations_are_refused_or_survived_honestly(nuscenes_root, tmp_path):
    cfg = NuScenesExtractConfig()
    files = sorted(p for p in nuscenes_root.rglob("*") if p.is_file() and p.suffix in (".json", ".jpg", ".bin", ".png"))

    def run(out, skip):
        return ns_extract.run_extract(cfg, nuscenes_root, out, workers=1, skip_corrupt=skip, progress=False)

    results = {f"{p.relative_to(nuscenes_root)} {k}": _check(nuscenes_root, p, k, run, tmp_path, i)
               for i, (p, k) in enumerate(_cases(files, seed=1))}
    assert sum(v != "n/a" for v in results.values()) >= CASES_PER_DATASET // 2, results
    assert any("refused" in v for v in results.values()), results
