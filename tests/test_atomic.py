"""Atomic writes: nothing half-written on failure, and outputs as readable as a plain open()/mkdir."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from pipeline.utils.atomic import atomic_directory, atomic_write_bytes, atomic_write_text, current_umask


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_current_umask_reads_without_changing_it():
    old = os.umask(0o027)
    try:
        assert current_umask() == 0o027
        assert current_umask() == 0o027
    finally:
        os.umask(old)


def test_atomic_files_and_folders_are_0644_and_0755(tmp_path, umask_022):
    atomic_write_bytes(tmp_path / "a" / "x.bin", b"123")
    atomic_write_text(tmp_path / "y.json", "{}")
    with atomic_directory(tmp_path / "tree") as tmp:
        (tmp / "sub").mkdir()
        atomic_write_bytes(tmp / "sub" / "z.bin", b"z")
    assert _mode(tmp_path / "a" / "x.bin") == 0o644
    assert _mode(tmp_path / "y.json") == 0o644
    assert _mode(tmp_path / "tree") == 0o755
    assert _mode(tmp_path / "tree" / "sub") == 0o755
    assert _mode(tmp_path / "tree" / "sub" / "z.bin") == 0o644


def test_atomic_modes_follow_a_stricter_umask(tmp_path):
    old = os.umask(0o077)
    try:
        atomic_write_bytes(tmp_path / "x.bin", b"1")
        with atomic_directory(tmp_path / "d"):
            pass
    finally:
        os.umask(old)
    assert _mode(tmp_path / "x.bin") == 0o600
    assert _mode(tmp_path / "d") == 0o700


def test_failed_writes_leave_nothing_behind(tmp_path):
    class Boom(bytes):
        pass

    (tmp_path / "keep").mkdir()
    (tmp_path / "keep" / "old.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_directory(tmp_path / "keep") as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("stage failed")
    assert [p.name for p in tmp_path.iterdir()] == ["keep"]
    assert (tmp_path / "keep" / "old.txt").read_text() == "old"
    with pytest.raises(TypeError):
        atomic_write_bytes(tmp_path / "f.bin", "not bytes")  # type: ignore[arg-type]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep"]


def test_every_file_of_the_tiny_world_and_its_extraction_is_world_readable(tiny_tree, tiny_robotcar):
    """What the synth and extract stages wrote (atomic writes included) has the plain-open() modes."""
    mask = current_umask()
    bad = []
    # (the roots themselves are pytest's private 0700 temporary folders, except the synth output)
    for p in [tiny_tree, *tiny_tree.rglob("*"), *tiny_robotcar["root"].rglob("*")]:
        want = (0o777 if p.is_dir() else 0o666) & ~mask
        if _mode(p) != want:
            bad.append(f"{p}: {oct(_mode(p))} != {oct(want)}")
    assert not bad, bad[:5]


def _dead_pid() -> int:
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_the_next_write_removes_what_a_killed_writer_left_and_nothing_else(tmp_path):
    import socket
    import subprocess
    import sys

    from pipeline.utils.atomic import remove_stale

    host, dead = socket.gethostname(), _dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        out = tmp_path / "frames"
        stale_dir = tmp_path / f".frames.{host}-{dead}.abc.partial"
        stale_dir.mkdir()
        (stale_dir / "half.jpg").write_bytes(b"\xff\xd8")
        stale_file = tmp_path / f".model.pt.{host}-{dead}.xyz.tmp"
        stale_file.write_bytes(b"half")
        running = tmp_path / f".frames.{host}-{live.pid}.def.partial"  # a live writer's: kept
        running.mkdir()
        other_host = tmp_path / f".frames.otherhost-{dead}.ghi.partial"  # not provably dead: kept
        other_host.mkdir()
        with atomic_directory(out) as tmp:
            (tmp / "a.txt").write_text("new")
        assert not stale_dir.exists() and running.is_dir() and other_host.is_dir()
        assert stale_file.exists()  # another path's leftovers wait for that path's next write
        atomic_write_bytes(tmp_path / "model.pt", b"complete")
        assert not stale_file.exists() and (tmp_path / "model.pt").read_bytes() == b"complete"
    finally:
        live.kill()
        live.wait()

    # killed between the two renames: the previous complete output sits at .<name>.old, the path is missing
    (tmp_path / "gone").mkdir()
    old = tmp_path / ".gone.old"
    (tmp_path / "gone").rename(old)
    (old / "kept.txt").write_text("previous")
    assert remove_stale(tmp_path / "gone") == [old]
    assert (tmp_path / "gone" / "kept.txt").read_text() == "previous" and not old.exists()
