"""The raw-tree index the extract stages depend on instead of the raw root."""

from __future__ import annotations

import json
import shutil

import pytest

from pipeline.data.raw_index import nuscenes_index, robotcar_index

DAY, NIGHT = "2014-12-09-13-21-02", "2014-12-16-18-44-24"


@pytest.fixture
def trees(tiny_tree, tmp_path):
    rc, ns = tmp_path / "robotcar", tmp_path / "nuscenes"
    shutil.copytree(tiny_tree / "robotcar", rc)
    shutil.copytree(tiny_tree / "nuscenes", ns)
    return rc, ns


def _rc(root, external=()):
    return json.dumps(robotcar_index(root, [DAY, NIGHT], external), sort_keys=True)


def test_a_copy_of_the_tree_has_the_same_index_and_holds_no_times(tiny_tree, trees):
    rc, ns = trees
    assert _rc(rc) == _rc(tiny_tree / "robotcar")  # copied: other paths, other mtimes
    assert nuscenes_index(ns, "v1.0-trainval") == nuscenes_index(tiny_tree / "nuscenes", "v1.0-trainval")
    index = robotcar_index(rc, [DAY, NIGHT])
    left = index["runs"][DAY]["blobs"]["stereo/left"]
    assert left["files"] == len(list((rc / DAY / "stereo" / "left").glob("*.png"))) and left["bytes"] > 0
    assert set(index["runs"][DAY]["files"]) == {f"{DAY}/stereo.timestamps", f"{DAY}/lms_front.timestamps",
                                                f"{DAY}/vo/vo.csv", f"{DAY}/gps/ins.csv"}
    assert any(k.startswith("models/") for k in index["root_files"])


def test_what_the_extraction_reads_changes_the_index_and_nothing_else_does(trees, tmp_path):
    rc, ns = trees
    before = _rc(rc)
    png = sorted((rc / DAY / "stereo" / "left").glob("*.png"))[3]
    png.write_bytes(png.read_bytes() + b"\0")  # a raw image of another size
    assert _rc(rc) != before
    png.write_bytes(png.read_bytes()[:-1])
    assert _rc(rc) == before
    vo = rc / DAY / "vo" / "vo.csv"
    original = vo.read_text()
    vo.write_text(original.replace("0", "1", 1))  # same size, other content: hashed, seen
    assert _rc(rc) != before
    vo.write_text(original)
    assert _rc(rc) == before
    extra = rc / DAY / "stereo" / "centre"  # a sensor the extraction never reads
    extra.mkdir(parents=True)
    (extra / "1.png").write_bytes(b"x")
    assert _rc(rc) == before
    listed = tmp_path / "test_split.txt"
    listed.write_text("1\n")
    with_list = _rc(rc, [str(listed)])
    listed.write_text("2\n")
    assert _rc(rc, [str(listed)]) != with_list  # a test list is read by content
    tables = nuscenes_index(ns, "v1.0-trainval")
    sweep = sorted((ns / "sweeps" / "CAM_FRONT").iterdir())[0]
    sweep.unlink()
    changed = nuscenes_index(ns, "v1.0-trainval")
    assert changed["blobs"]["sweeps/CAM_FRONT"]["files"] == tables["blobs"]["sweeps/CAM_FRONT"]["files"] - 1
    assert changed["tables"] == tables["tables"]


def test_the_cli_writes_the_index_atomically(trees, tmp_path, runner):
    from stages.cli import app
    from tests.conftest import PARAMS

    rc, ns = trees
    out = tmp_path / "interim" / "robotcar.index.json"
    out.parent.mkdir()
    r = runner.invoke(app, ["extract", "index", "robotcar", "--out", str(out), "--root", str(rc),
                            "--params", str(PARAMS)])
    assert r.exit_code == 0, r.output
    assert json.loads(out.read_text()) == json.loads(json.dumps(robotcar_index(rc, [DAY, NIGHT])))
    assert [p.name for p in out.parent.iterdir()] == [out.name]
    r = runner.invoke(app, ["extract", "index", "nuscenes", "--out", str(tmp_path / "n.json"), "--root",
                            str(tmp_path / "nope"), "--params", str(PARAMS)])
    assert r.exit_code != 0 and "expected the nuScenes dataroot" in r.output
