"""A small fingerprint of a raw dataset tree, so DVC never hashes the tree itself.

A DVC dependency on the raw root makes DVC md5 every file of every sensor before the stage runs (about
300 GB for nuScenes trainval) and after any change. The extraction stages depend instead on an index JSON
written by ``promptmono extract index`` (stages ``raw_index_*``, ``always_changed`` so they run on every
``dvc repro``, in seconds): the *content* (sha256) of the small files that define the data (timestamps,
poses, camera models, extrinsics, the nuScenes tables, test lists and mappings), and per blob folder the
number of files, their total size and a digest of their names and sizes. When the index's bytes are
unchanged, DVC skips the extraction.

What it does not see: a blob (image, LiDAR scan) rewritten in place with the same name and byte size. After
replacing raw files that way, run ``dvc repro --force extract_robotcar`` (or ``extract_nuscenes``). The index
holds no modification times, so copying or re-rendering a tree with identical content leaves it unchanged.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Iterable, Mapping

from pipeline.utils.hashing import sha256_file

#: RobotCar files hashed by content, per run folder (docs/reference/raw_formats.md §A2, A3, A6)
ROBOTCAR_RUN_FILES = ("stereo.timestamps", "lms_front.timestamps", "vo/vo.csv", "gps/ins.csv")
#: RobotCar blob folders, per run (names and sizes only)
ROBOTCAR_RUN_BLOBS = ("stereo/left", "lms_front")
#: RobotCar folders of the root hashed by content (camera models + LUTs, extrinsics; docs/reference/raw_formats.md §A5)
ROBOTCAR_ROOT_FOLDERS = ("models", "extrinsics")
#: nuScenes blob folders read by the extraction (CAM_FRONT keyframes and sweeps, LIDAR_TOP keyframes; maps)
NUSCENES_BLOBS = ("samples/CAM_FRONT", "sweeps/CAM_FRONT", "samples/LIDAR_TOP", "maps")


def _walk(folder: Path) -> Iterable[tuple[str, int]]:
    """(relative posix name, size) of every file under ``folder``, sorted; nothing if it is absent."""
    out = []
    stack = [folder]
    while stack:
        current = stack.pop()
        try:
            entries = list(os.scandir(current))
        except FileNotFoundError:
            continue
        for e in entries:
            if e.is_dir(follow_symlinks=True):
                stack.append(Path(e.path))
            elif e.is_file(follow_symlinks=True):
                out.append((Path(e.path).relative_to(folder).as_posix(), e.stat().st_size))
    return sorted(out)


def blob_digest(folder: Path) -> dict:
    """``{files, bytes, names_sizes_sha256}`` of a folder of blobs, or ``{"absent": true}``."""
    if not folder.is_dir():
        return {"absent": True}
    h = hashlib.sha256()
    files = total = 0
    for name, size in _walk(folder):
        h.update(f"{name}:{size}\n".encode())
        files += 1
        total += size
    return {"files": files, "bytes": total, "names_sizes_sha256": h.hexdigest()}


def content_digests(root: Path, paths: Iterable[Path]) -> dict[str, str]:
    """Relative path -> sha256 of each existing file (absent files map to ``"absent"``)."""
    return {p.relative_to(root).as_posix(): (sha256_file(p) if p.is_file() else "absent") for p in paths}


def external_digests(paths: Iterable[str]) -> dict[str, dict | str]:
    """Files outside the root (test lists, mappings) by content; folders (released GT, ADDS's release) by
    names and sizes; keyed by the path as configured."""
    out: dict[str, dict | str] = {}
    for raw in sorted(set(paths)):
        p = Path(raw)
        if p.is_dir():
            out[raw] = blob_digest(p)
            sibling = p.with_name(p.name + "_gt")  # ADDS's release keeps its GT beside the images
            if sibling.is_dir():
                out[raw + "_gt"] = blob_digest(sibling)
        else:
            out[raw] = sha256_file(p) if p.is_file() else "absent"
    return out


def robotcar_index(root: str | Path, runs: Iterable[str], external: Iterable[str] = ()) -> dict:
    """The index of a RobotCar root for ``runs`` (module docstring)."""
    root = Path(root)
    small = [p for name in ROBOTCAR_ROOT_FOLDERS for p in sorted((root / name).glob("*")) if p.is_file()]
    out: dict = {"dataset": "robotcar", "root_files": content_digests(root, small), "runs": {}}
    for run in sorted(runs):
        folder = root / run
        out["runs"][run] = {
            "present": folder.is_dir(),
            "files": content_digests(root, [folder / f for f in ROBOTCAR_RUN_FILES]),
            "blobs": {b: blob_digest(folder / b) for b in ROBOTCAR_RUN_BLOBS},
        }
    out["external"] = external_digests(external)
    return out


def nuscenes_index(root: str | Path, version: str) -> dict:
    """The index of a nuScenes dataroot for ``version`` (module docstring)."""
    root = Path(root)
    tables = sorted((root / version).glob("*.json"))
    return {"dataset": "nuscenes", "version": version, "tables": content_digests(root, tables),
            "blobs": {b: blob_digest(root / b) for b in NUSCENES_BLOBS}}


def external_paths(cfg_maps: Iterable[Mapping[str, str]]) -> list[str]:
    """Every path of the given run -> path params (test lists, mappings, released GT, ADDS release)."""
    return [p for m in cfg_maps for p in m.values()]
