"""``train.threads``: the count a run takes from the cores other processes leave free (pipeline.train.threads)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
import torch

from pipeline.config import load_params
from pipeline.train.threads import (
    ThreadPolicy,
    competing_cpu_seconds,
    competing_load,
    free_cores,
    parse_threads,
)
from tests.conftest import PARAMS

TICK = os.sysconf("SC_CLK_TCK")


@pytest.fixture
def restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_free_cores_rounds_the_competing_load_to_whole_cores():
    assert free_cores(0.0, 2) == 2
    assert free_cores(0.4, 2) == 2  # a light background job: both threads
    assert free_cores(0.67, 2) == 1  # one busy process sharing 2 cores with two threads gets 2/3 of a core
    assert free_cores(1.0, 2) == 1
    assert free_cores(5.0, 2) == 1  # never below one
    assert free_cores(0.6, 16) == 15 and free_cores(-0.1, 4) == 4


def _stat(pid: int, ppid: int, cpu_ticks: int, nice: int, name: str = "python") -> str:
    # fields: pid (comm) state ppid pgrp session tty tpgid flags minflt cminflt majflt cmajflt utime stime cutime
    # cstime priority nice ...
    utime, stime = cpu_ticks - cpu_ticks // 4, cpu_ticks // 4
    return f"{pid} ({name}) R {ppid} 1 1 0 -1 0 0 0 0 0 {utime} {stime} 0 0 20 {nice} 1 0 100 0 0\n"


def test_competing_cpu_seconds_counts_other_processes_at_our_priority_only(tmp_path):
    me = os.getpid()
    procs = {
        me: (1, 500, 0, "pytest"),
        90001: (me, 300, 0, "loader worker"),  # our child: not competing
        90002: (90001, 200, 0, "grandchild"),  # our grandchild: not competing
        90003: (1, 1000, 0, "busy (loop) x"),  # an equal-priority process, name with spaces and parentheses
        90004: (1, 4000, 10, "niced"),  # niced background: yields to us, not counted
        90005: (1, 70, -5, "urgent"),  # higher priority: counted
    }
    for pid, (ppid, ticks, nice, name) in procs.items():
        (tmp_path / str(pid)).mkdir()
        (tmp_path / str(pid) / "stat").write_text(_stat(pid, ppid, ticks, nice, name))
    (tmp_path / "self").mkdir()  # non-numeric entries are skipped
    (tmp_path / "90006").mkdir()  # a process that vanished between listing and reading
    got = competing_cpu_seconds(tmp_path)
    assert got == {90003: pytest.approx(1000 / TICK), 90005: pytest.approx(70 / TICK)}


def test_competing_load_is_the_cpu_used_over_the_window_in_cores():
    before = {1: 10.0, 2: 5.0}
    after = {1: 11.5, 2: 5.0, 3: 0.5}  # pid 3 started inside the window
    assert competing_load(before, after, 2.0) == pytest.approx(1.0)
    assert competing_load(before, before, 0.0) == 0.0


def test_auto_takes_the_free_cores_at_the_start_and_rechecks_after_its_interval(restore_threads):
    clock = [100.0]
    busy = [0.0]  # CPU seconds the competing process has used

    def snapshot():
        return {4242: busy[0]}

    def sleep(seconds):  # the start's sample: one process using a whole core meanwhile
        clock[0] += seconds
        busy[0] += seconds

    policy = ThreadPolicy("auto", recheck_seconds=30.0, clock=lambda: clock[0], snapshot=snapshot, sleep=sleep)
    policy.available = 2
    policy.adaptive = True
    policy.start(step=0)
    assert torch.get_num_threads() == 1 and policy.history == [(0, 1)]
    clock[0] += 10.0  # the process has gone quiet
    policy.step(7)  # before the interval: no re-check (one would give both cores back)
    assert policy.history == [(0, 1)]
    clock[0] += 25.0  # 35 s since the start's sample
    policy.step(20)
    assert torch.get_num_threads() == 2 and policy.history == [(0, 1), (20, 2)]
    clock[0] += 31.0
    policy.step(40)  # still quiet: no change, nothing recorded
    assert policy.history == [(0, 1), (20, 2)]


def test_a_fixed_count_or_null_never_looks_at_the_load(restore_threads):
    def fail():
        raise AssertionError("a fixed setting must not sample the load")

    fixed = ThreadPolicy(1, snapshot=fail)
    fixed.start(3)
    fixed.step(100)
    assert torch.get_num_threads() == 1 and fixed.history == [(3, 1)]
    torch.set_num_threads(2)
    default = ThreadPolicy(None, snapshot=fail)
    default.start(0)
    default.step(5)
    assert torch.get_num_threads() == 2 and default.history == []


def test_the_real_proc_scan_excludes_our_children_and_includes_an_orphaned_busy_process():
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    # an orphan: started by a shell that exits at once, so its parent is no longer us
    out = subprocess.run(["sh", "-c", f"{sys.executable} -c 'import time; time.sleep(30)' >/dev/null 2>&1 & echo $!"],
                         capture_output=True, text=True, check=True)
    orphan = int(out.stdout.strip())
    try:
        time.sleep(0.2)
        seen = competing_cpu_seconds()
        assert os.getpid() not in seen and child.pid not in seen
        assert orphan in seen
    finally:
        child.kill()
        child.wait()
        os.kill(orphan, 9)


def test_params_accept_auto_a_count_or_null_and_name_the_range():
    assert load_params(PARAMS).train.threads == "auto"
    assert load_params(PARAMS, ["train.threads=3"]).train.threads == 3
    assert load_params(PARAMS, ["train.threads=null"]).train.threads is None
    with pytest.raises(Exception, match="train.threads"):
        load_params(PARAMS, ["train.threads=0"])
    assert parse_threads("auto") == "auto" and parse_threads("2") == 2 and parse_threads("null") is None
