"""The intra-op thread count of a training run on CPU (``train.threads``).

``train.threads`` is a count, ``null`` (torch's default: one thread per core) or ``auto``: the cores that
other processes leave free. Why: torch's CPU kernels run on OpenMP threads that meet at a barrier after
every operation, so a step goes at the pace of its slowest thread; with as many threads as cores, one busy
process beside the run parks one of them for a scheduler time slice at almost every operation, and on 2
cores the run then keeps about a third of its solo speed, less than with one thread.

``auto``: at the start of the run (over :data:`START_SAMPLE_SECONDS`) and then every ``recheck_seconds``
of training, :func:`competing_cpu_seconds` sums the CPU time used by other processes that compete at this
process's priority or higher (nice value <= its own: niced background work yields to the run and is not
counted), this process's own descendants (data-loading workers) excepted. Over the window that is a load
in cores; the run takes the cores it may use (``os.sched_getaffinity``) minus that load, rounded to the
nearest whole core, at least one. A busy single-threaded process on 2 cores thus leaves the run one
thread, and when it ends the next check gives both back.

Numerics: the thread count changes the float rounding of reductions (a step with 1 and with 2 threads
differs by ~1e-7 relative in the loss), so runs are bit-identical when they use the same counts: a fixed
count reproduces across machines and loads; ``auto`` records the counts it chose (the run summary).
Linux only (``/proc``); elsewhere ``auto`` means torch's default.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Callable, Optional, Union

import torch

AUTO = "auto"
#: how long the start of a run samples the other processes' CPU use before choosing (seconds)
START_SAMPLE_SECONDS = 0.5
#: how often a running ``auto`` run re-checks (seconds of training)
RECHECK_SECONDS = 30.0

ThreadSetting = Union[str, int, None]


def parse_threads(text: str) -> ThreadSetting:
    """``"auto"`` | ``"null"`` (torch's default) | a count, from a command line."""
    if text in (AUTO, "null", "none", ""):
        return None if text != AUTO else AUTO
    return int(text)


def _stat_fields(path: Path) -> Optional[list[str]]:
    """The fields of a /proc/<pid>/stat after the command name (field 3 on), or None if it vanished."""
    try:
        text = path.read_text()
    except OSError:
        return None
    return text[text.rfind(")") + 2:].split()


def competing_cpu_seconds(proc: Path = Path("/proc")) -> dict[int, float]:
    """CPU seconds (user + system) so far of every process that competes with this one: not this process or
    one of its descendants, and with a nice value <= this process's. ``{pid: seconds}``."""
    tick = os.sysconf("SC_CLK_TCK")
    me = os.getpid()
    parents, cpu, nice = {}, {}, {}
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        fields = _stat_fields(entry / "stat")
        if fields is None or len(fields) < 17:
            continue
        pid = int(entry.name)
        # fields[k] is stat field k + 3 (1-based): ppid 4, utime 14, stime 15, nice 19
        parents[pid], cpu[pid], nice[pid] = int(fields[1]), (int(fields[11]) + int(fields[12])) / tick, int(fields[16])
    own_nice = nice.get(me, os.getpriority(os.PRIO_PROCESS, 0))

    def descends_from_me(pid: int) -> bool:
        seen = 0
        while pid > 1 and seen < 64:
            if pid == me:
                return True
            pid, seen = parents.get(pid, 0), seen + 1
        return False

    return {pid: s for pid, s in cpu.items() if nice[pid] <= own_nice and not descends_from_me(pid)}


def competing_load(before: dict[int, float], after: dict[int, float], seconds: float) -> float:
    """The competing processes' CPU use between two :func:`competing_cpu_seconds` snapshots, in cores."""
    if seconds <= 0:
        return 0.0
    used = sum(max(0.0, s - before.get(pid, 0.0)) for pid, s in after.items())
    return used / seconds


def free_cores(load: float, available: int) -> int:
    """``available`` cores minus ``load`` (cores) rounded to the nearest whole core, within [1, available]."""
    return max(1, min(available, math.floor(available - load + 0.5)))


class ThreadPolicy:
    """Applies ``train.threads`` to this process: :meth:`start` once, :meth:`step` before every step.

    ``history``: ``[(step, threads)]``, each count the run switched to and the step it took effect at."""

    def __init__(self, setting: ThreadSetting, recheck_seconds: float = RECHECK_SECONDS,
                 clock: Callable[[], float] = time.monotonic,
                 snapshot: Callable[[], dict[int, float]] = competing_cpu_seconds,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.setting = setting
        self.recheck_seconds = recheck_seconds
        self.clock, self.snapshot, self.sleep = clock, snapshot, sleep
        self.available = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        self.adaptive = setting == AUTO and Path("/proc/self/stat").exists()
        self.history: list[tuple[int, int]] = []
        self._window: tuple[float, dict[int, float]] | None = None

    def start(self, step: int = 0) -> None:
        if isinstance(self.setting, int):
            self._apply(step, self.setting)
        elif self.adaptive:
            self._window = (self.clock(), self.snapshot())
            self.sleep(START_SAMPLE_SECONDS)
            self._recheck(step)

    def step(self, step: int) -> None:
        if self.adaptive and self._window is not None and self.clock() - self._window[0] >= self.recheck_seconds:
            self._recheck(step)

    def _recheck(self, step: int) -> None:
        t0, before = self._window
        now, after = self.clock(), self.snapshot()
        self._window = (now, after)
        self._apply(step, free_cores(competing_load(before, after, now - t0), self.available))

    def _apply(self, step: int, threads: int) -> None:
        if not self.history or self.history[-1][1] != threads:
            torch.set_num_threads(threads)
            self.history.append((step, threads))
