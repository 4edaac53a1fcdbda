"""The documented real-data DVC routes, run by DVC on the tiny world.

In a scratch copy of this checkout (bench/faults.py's: a fresh git + DVC repository, micro profiles) whose
``extract.robotcar.root`` is a RobotCar tree outside the repository, as a real one is unpacked (the tiny
world's, rendered once for the test run; docs/real_data.md §2): the extraction depends on the raw-tree index,
not on the tree (a touched raw file does not rerun it, a changed one does), and ``translation.reuse`` keeps a
trained GAN when the RobotCar crop setting changes (the GAN is copied, not retrained; translation and pairs
follow the new crop; the nuScenes GANs are untouched).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]


def _faults():
    spec = importlib.util.spec_from_file_location("faults_bench", REPO / "bench" / "faults.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their annotations through it
    spec.loader.exec_module(module)
    return module


def _set_params(repo: Path, values: dict) -> None:
    params = yaml.safe_load((repo / "params.yaml").read_text())
    for dotted, value in values.items():
        *parents, last = dotted.split(".")
        node = params
        for key in parents:
            node = node[key]
        node[last] = value
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def _ran(output: str, stage: str) -> bool:
    return f"Running stage '{stage}'" in output


def _unpacked_robotcar(tree: Path, dst: Path) -> Path:
    """A copy of the RobotCar raw tree ``tree`` at ``dst`` with what a real unpacked tree holds (no synthetic
    ground truth); a copy, since the test touches its files and the shared tree is read-only."""
    shutil.copytree(tree, dst, ignore=shutil.ignore_patterns("synthetic_gt"))
    return dst


@pytest.mark.slow
def test_index_deps_and_gan_reuse_under_dvc(tmp_path, tiny_tree):
    f = _faults()
    repo = f.make_scratch(tmp_path / "repo")
    raw = _unpacked_robotcar(tiny_tree / "robotcar", tmp_path / "robotcar")
    _set_params(repo, {"extract.robotcar.root": str(raw)})
    first = f.sh([f.DVC, "repro", "gan_train@robotcar-night"], repo, check=True).stdout
    for stage in ("raw_index_robotcar", "extract_robotcar", "gan_train@robotcar-night"):
        assert _ran(first, stage), stage
    assert not _ran(first, "synth"), first  # a raw root outside the repository is a dependency, not rendered
    # the index: a touched raw image (new mtime, same bytes) leaves the extraction cached; a changed one does not
    png = sorted((raw / "2014-12-09-13-21-02/stereo/left").glob("*.png"))[0]
    os.utime(png, (1, 1))
    again = f.sh([f.DVC, "repro", "extract_robotcar"], repo, check=True).stdout
    assert _ran(again, "raw_index_robotcar") and not _ran(again, "extract_robotcar"), again
    # reuse: copy the trained GAN out of DVC's way, switch the crop to M*, keep the GAN
    kept = repo / "data" / "external" / "gan" / "robotcar-night"
    shutil.copytree(repo / "models" / "cyclegan" / "robotcar-night", kept)
    trained = json.loads((kept / "train.json").read_text())
    assert trained["source"] == "train"
    nuscenes_gans = [f.DVC, "status", "gan_train@nuscenes-night", "gan_train@nuscenes-rain"]
    before = f.sh(nuscenes_gans, repo, check=True).stdout
    _set_params(repo, {"extract.robotcar.setting": "Mstar",
                       "translation.reuse.robotcar-night": "data/external/gan/robotcar-night"})
    assert f.sh(nuscenes_gans, repo, check=True).stdout == before  # one param per GAN key
    status = f.sh([f.DVC, "status", "gan_train@robotcar-night"], repo, check=True).stdout
    assert "translation.reuse.robotcar-night" in status, status
    out = f.sh([f.DVC, "repro", "pairs@robotcar"], repo, check=True).stdout
    for stage in ("extract_robotcar", "gan_train@robotcar-night", "gan_translate@robotcar-night", "pairs@robotcar"):
        assert _ran(out, stage), (stage, out[-3000:])
    record = json.loads((repo / "models/cyclegan/robotcar-night/train.json").read_text())
    assert record["source"] == "reuse" and record["reused_from"] == "data/external/gan/robotcar-night"
    assert record["reused_train_record"] == trained
    for name in ("latest_net_G_A.pth", "latest_net_G_B.pth"):
        assert (repo / "models/cyclegan/robotcar-night" / name).read_bytes() == (kept / name).read_bytes()
    assert "dvclive" not in {p.name for p in (repo / "models/cyclegan/robotcar-night").iterdir()}
    translated = json.loads((repo / "data/translated/robotcar/night/translated.json").read_text())
    assert json.loads((repo / "data/interim/robotcar/summary.json").read_text())["size"] == [576, 320]
    assert translated["images"] > 0
    # a reuse folder that is not a GAN is a one-line error
    _set_params(repo, {"translation.reuse.robotcar-night": "data/external/gan/missing"})
    bad = f.sh([f.DVC, "repro", "gan_train@robotcar-night"], repo)
    assert bad.returncode != 0 and "expected a trained CycleGAN folder" in bad.stdout + bad.stderr
