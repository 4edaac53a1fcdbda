"""Faults survived by the DVC pipeline, with a table of what was tried and what was lost.

    .venv/bin/python bench/faults.py                 # every case: ~15 min on 2 CPU cores (reports/faults.md)
    .venv/bin/python bench/faults.py --quick         # CI (tests/test_faults.py): extraction (kill, full disk), lock
    .venv/bin/python bench/faults.py --keep /tmp/f   # keep the scratch repository for a look afterwards

Everything runs in a scratch copy of this checkout (its tracked and untracked, not ignored files, a fresh
git repository and a fresh DVC cache) on the ``tiny`` synthetic world with micro GAN and training profiles
(:data:`MICRO_PARAMS`), so nothing here touches this checkout's data, cache or run cache. Cases:

* **reference**: an uninterrupted ``dvc repro``; every later state is compared with its ``dvc.lock``: the
  hash of every cached output, and every metrics/report file with its timing fields removed (wall times
  differ between runs, nothing else may).
* **SIGKILL inside a stage** (each stage, or the quick subset): ``dvc repro --force --single-item STAGE``
  killed with SIGKILL (the whole process group: DVC and the stage command) at a random point of the
  stage's work (training: after a random checkpoint; a folder output: after a random share of its files
  has been written; other stages: a random share of the command's reference time), once its command has
  started. Then: each output of the stage must be absent or complete (identical to the reference: never
  half-written in place), and ``dvc repro --no-run-cache`` (so the stage really runs again: training
  resumes from its checkpoint) must end with a ``dvc.lock`` identical to the reference and no debris
  (``*.partial`` / ``*.tmp`` / ``.*.old``) left.
* **two ``dvc repro`` at once**: the second must refuse with DVC's lock message while the first finishes
  unharmed (its outputs identical to the reference).
* **disk full** (root only: a small tmpfs): extraction, translation and a training checkpoint write, each
  run by its stage command on a tmpfs too small for it, holding the previous complete output (or the
  last checkpoint): a one-line error (no traceback), the previous output (last checkpoint) intact, no
  debris; then with space (the tmpfs remounted larger) the same command completes, with the reference's
  output (training: resumes from the kept checkpoint and ends with the reference's weights).
* **bad input** (not in ``--quick``): the fuzz tests of bad params and corrupt raw files and the divergence
  test (``tests/test_config_fuzz.py``, ``tests/test_reader_fuzz.py``, the diverging-loss tests), run by
  pytest, counted per test.

Writes ``reports/faults.md`` (one row per fault or input kind: tried, survived, anything lost) and
``reports/faults.json``; exits 1 if any case was not survived.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator, Optional

import yaml

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DVC = str(BIN / "dvc")

#: params of the scratch pipeline: the tiny world, GANs of a few iterations, a few training steps with a
#: checkpoint after every step (so a kill inside training has a checkpoint to resume from)
MICRO_PARAMS = {
    "synth.profile": "tiny",
    "translation.profile": "demo",
    "translation.profiles.demo.n_epochs": 1,
    "translation.profiles.demo.n_epochs_decay": 1,
    "translation.profiles.demo.iterations_per_epoch": 2,
    "translation.profiles.demo.sample_every": 100,
    "train.profile": "demo",
    "train.profiles.demo.size": {"robotcar": [128, 64], "nuscenes": [128, 64]},
    "train.profiles.demo.epochs": 3,
    "train.profiles.demo.steps_per_epoch": 2,
    "train.profiles.demo.batch_size": 2,
    "train.profiles.demo.final_epochs": 1,
    "train.profiles.demo.checkpoint_every": 1,
    "train.profiles.demo.log_every": 1,
    "train.profiles.demo.preview_every": 100,
    "eval.bootstrap_resamples": 100,
    "eval.qualitative_per_condition": 1,
}
#: ``--quick`` (CI, under two minutes): only the first stages of the RobotCar chain (render, extraction), the
#: kill inside extraction (a directory tree written by worker processes), the lock (held by the render), and
#: a full disk during extraction; training's SIGKILL resume is a test of its own (tests/test_train.py) and
#: in the full run
QUICK_TARGETS = ("extract_robotcar",)
QUICK_KILLS = ("extract_robotcar",)
QUICK_CONCURRENT = "synth"  # long enough (~20 s) for the second run to meet the first
#: a full disk during extraction (its workers run on pipeline.utils.workers, where a dead worker is an error;
#: multiprocessing.Pool hung there once in three tries); a hang is still reported after HANG_SECONDS
QUICK_DISK_FULL = (("extract_robotcar", "--out"),)
#: the full run's concurrent-run and disk-full cases
CONCURRENT = "train@robotcar"
DISK_FULL = (("extract_robotcar", "--out"), ("gan_translate@robotcar-night", "--out"))
#: the folders a stage writes its directory output in before moving it into place (atomic_directory; the
#: CycleGAN's resumable work folder)
WORK_SUFFIXES = (".partial", ".resume")
#: a stage command on a full disk that has not exited after this long is reported as hung
HANG_SECONDS = 300
DEBRIS = re.compile(r"(\.partial|\.tmp|^\..*\.old)$")
#: metrics keys that hold wall times or rates, or where a run resumed (differ between any two runs)
TIMING_KEY = re.compile(r"(seconds|_per_second|_s$|^time|timestamp|elapsed|duration|^resumed_from$)", re.I)
#: DVC's refusals: the repository lock, or (DVC 3 `repro`) the read/write lock of the paths a run holds
LOCK_MESSAGES = ("Unable to acquire lock", "is busy, it is being blocked by")


@dataclass
class Case:
    fault: str  # what was done
    target: str  # the stage or command it was done to
    tried: bool = True
    survived: bool = False
    lost: str = ""  # what was lost or left wrong ("" = nothing)
    details: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------------------
# scratch repository
# --------------------------------------------------------------------------------------------------


def _env() -> dict:
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", DVC_NO_ANALYTICS="1",
               PYTHONHASHSEED="0", GIT_AUTHOR_NAME="faults", GIT_AUTHOR_EMAIL="faults@localhost",
               GIT_COMMITTER_NAME="faults", GIT_COMMITTER_EMAIL="faults@localhost")
    env.pop("PYTHONPATH", None)
    return env


def sh(args: list[str], cwd: Path, timeout: float = 900, check: bool = False) -> subprocess.CompletedProcess:
    p = subprocess.run(args, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    return p


def _set(tree: dict, dotted: str, value) -> None:
    *parents, last = dotted.split(".")
    for key in parents:
        tree = tree.setdefault(key, {})
    tree[last] = value


def make_scratch(dst: Path) -> Path:
    """A copy of this checkout's source (tracked + untracked, not ignored) as a fresh git + DVC repository."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True,
                            check=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        src = ROOT / rel
        if src.is_file() and not rel.startswith((".dvc/cache", ".dvc/tmp")):
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    params = yaml.safe_load((dst / "params.yaml").read_text())
    for key, value in MICRO_PARAMS.items():
        _set(params, key, value)
    (dst / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    (dst / "dvc.lock").unlink(missing_ok=True)
    sh(["git", "init", "-q"], dst, check=True)
    sh(["git", "add", "-A"], dst, check=True)
    sh(["git", "commit", "-qm", "scratch"], dst, check=True)
    return dst


def stage_names(repo: Path) -> list[str]:
    out = sh([DVC, "stage", "list", "--name-only"], repo, check=True).stdout.split()
    return [s for s in out if s]


def read_lock(repo: Path) -> dict:
    path = repo / "dvc.lock"
    return yaml.safe_load(path.read_text())["stages"] if path.is_file() else {}


def _strip_timings(obj):
    if isinstance(obj, dict):
        return {k: _strip_timings(v) for k, v in obj.items() if not TIMING_KEY.search(str(k))}
    if isinstance(obj, list):
        return [_strip_timings(v) for v in obj]
    return obj


def content_hash(path: Path) -> Optional[str]:
    """md5 of a file or a directory tree (relative paths + bytes); JSON metrics with their timing keys
    removed; None when the path does not exist."""
    if not path.exists():
        return None
    h = hashlib.md5()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        h.update(f.relative_to(path).as_posix().encode() if f != path else b"")
        data = f.read_bytes()
        if f.suffix == ".json":
            with contextlib.suppress(ValueError):
                data = json.dumps(_strip_timings(json.loads(data)), sort_keys=True).encode()
        h.update(hashlib.md5(data).digest())
    return h.hexdigest()


def output_hashes(repo: Path, lock: dict, stages: Optional[list[str]] = None) -> dict[str, Optional[str]]:
    """path -> content hash of every output (outs and metrics/plots) of ``stages`` (all in the lock)."""
    out = {}
    for name, stage in lock.items():
        if stages is not None and name not in stages:
            continue
        for o in stage.get("outs", []):
            out[o["path"]] = content_hash(repo / o["path"])
    return out


def lock_digest(lock: dict) -> dict[str, dict]:
    """stage -> {path: md5} of cached outputs and the deps' hashes (what a rerun must reproduce)."""
    digest = {}
    for name, stage in lock.items():
        digest[name] = {f"dep:{d['path']}": d.get("md5") for d in stage.get("deps", [])}
        for o in stage.get("outs", []):
            if not o["path"].startswith(("metrics/", "reports/")):  # timings: compared by content_hash instead
                digest[name][f"out:{o['path']}"] = o.get("md5")
    return digest


def find_debris(repo: Path) -> list[str]:
    found = []
    for top in ("data", "models", "metrics", "reports"):
        base = repo / top
        if base.is_dir():
            found += [p.relative_to(repo).as_posix() for p in base.rglob("*") if DEBRIS.search(p.name)]
    return sorted(found)


def diff_against(reference: dict, repo: Path, ref_hashes: dict, stages: Optional[list[str]] = None) -> list[str]:
    """What differs from the reference: lock entries and output contents (empty = identical)."""
    lock = read_lock(repo)
    ref_digest, digest = lock_digest(reference), lock_digest(lock)
    wrong = []
    for name in (stages or reference):
        if digest.get(name) != ref_digest.get(name):
            keys = sorted(k for k in set(ref_digest.get(name, {})) | set(digest.get(name, {}))
                          if ref_digest.get(name, {}).get(k) != digest.get(name, {}).get(k))
            wrong.append(f"{name}: dvc.lock differs ({', '.join(keys) or 'missing'})")
    now = output_hashes(repo, reference, stages)
    wrong += [f"{p}: content differs" for p, h in now.items() if h != ref_hashes.get(p)]
    return wrong


# --------------------------------------------------------------------------------------------------
# processes
# --------------------------------------------------------------------------------------------------


def _session_commands(sid: int) -> list[str]:
    cmds = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if os.getsid(int(proc.name)) != sid:
                continue
            cmds.append((proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"))
        except (OSError, ProcessLookupError):
            continue
    return cmds


def wait_for_command(p: subprocess.Popen, needle: str, timeout: float = 300) -> float:
    """Seconds until a process of ``p``'s session runs a command containing ``needle``; -1 if ``p`` ended."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        if p.poll() is not None:
            return -1.0
        if any(needle in c and "dvc" not in c.split(" ")[0] for c in _session_commands(p.pid)):
            return time.perf_counter() - t0
        time.sleep(0.05)
    raise TimeoutError(f"no command with {needle!r} after {timeout} s")


def start(args: list[str], repo: Path, log: Path) -> subprocess.Popen:
    return subprocess.Popen(args, cwd=repo, env=_env(), stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def stage_command_needle(lock: dict, stage: str) -> str:
    """A piece of the stage's command line that identifies its process (``-m stages <subcommand> ...``)."""
    cmd = lock[stage]["cmd"]
    return cmd.split("python ", 1)[-1][:60]


# --------------------------------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------------------------------


def reference_run(repo: Path, targets: tuple[str, ...]) -> tuple[dict, dict, dict[str, float]]:
    """An uninterrupted repro, stage by stage (to time each): (lock, output hashes, stage -> seconds)."""
    seconds = {}
    order = stage_names(repo)  # dvc.yaml order: upstream first
    if targets:
        needed = set()
        for t in targets:
            needed |= set(re.findall(r'^"([^"]+)";$', sh([DVC, "dag", "--dot", t], repo, check=True).stdout, re.M))
        order = [s for s in order if s in needed]
    for stage in order:
        t0 = time.perf_counter()
        sh([DVC, "repro", "--single-item", stage], repo, check=True)
        seconds[stage] = time.perf_counter() - t0
    lock = read_lock(repo)
    return lock, output_hashes(repo, lock), seconds


def command_seconds(repo: Path, lock: dict, stage: str, wall: float) -> float:
    """The stage command's own wall time in the reference run (its metrics' ``stage_seconds``), else ``wall``."""
    for o in lock[stage].get("outs", []):
        path = repo / o["path"]
        if o["path"].startswith("metrics/") and path.suffix == ".json" and path.is_file():
            with contextlib.suppress(ValueError, AttributeError):
                value = json.loads(path.read_text()).get("stage_seconds")
                if value:
                    return float(value)
    return wall


def fresh_start(repo: Path, lock: dict, stage: str) -> None:
    """Remove the stage's scratch state that is not a DVC output (training's --checkpoints), so a forced
    run does the whole work again instead of resuming at the end."""
    cmd = lock[stage]["cmd"].split()
    if "--checkpoints" in cmd:
        shutil.rmtree(repo / cmd[cmd.index("--checkpoints") + 1], ignore_errors=True)


def kill_trigger(repo: Path, lock: dict, stage: str, fraction: float):
    """A predicate that becomes true part-way through the stage's writing, and what it waits for:

    * training (``--checkpoints``): the checkpoint has been replaced ``k`` times (``k`` of the run's steps,
      one checkpoint per step in :data:`MICRO_PARAMS`), so the kill lands between two steps' worth of work;
    * a directory output: its temporary ``.partial`` folder (or a CycleGAN's ``.resume`` work folder) holds
      ``k`` of the reference's files;
    * otherwise None (the kill is timed instead)."""
    cmd = lock[stage]["cmd"].split()
    if "--checkpoints" in cmd:
        ckpt = repo / cmd[cmd.index("--checkpoints") + 1] / "last.pt"
        steps = MICRO_PARAMS["train.profiles.demo.epochs"] * MICRO_PARAMS["train.profiles.demo.steps_per_epoch"]
        k = 1 + int(fraction * (steps - 2))  # 1 .. steps - 1: never after the last step
        seen: set = set()

        def checkpoints_written() -> bool:
            with contextlib.suppress(FileNotFoundError):
                seen.add(ckpt.stat().st_ino)
            return len(seen) >= k

        return checkpoints_written, f"checkpoint {k} of {steps}"
    for o in lock[stage].get("outs", []):
        if o.get("nfiles"):
            out = repo / o["path"]
            k = max(1, int(fraction * o["nfiles"]))
            prefix = f".{out.name}."

            def partial_files(out: Path = out, prefix: str = prefix, k: int = k) -> bool:
                work = [p for p in out.parent.glob(f"{prefix}*") if p.name.endswith(WORK_SUFFIXES)]
                for tmp in work:
                    with contextlib.suppress(OSError):
                        if sum(1 for p in tmp.rglob("*") if p.is_file()) >= k:
                            return True
                return False

            return partial_files, f"{k} of {o['nfiles']} files of {o['path']} written"
    return None, ""


def kill_inside(repo: Path, stage: str, reference: dict, ref_hashes: dict, seconds: float, rng: random.Random,
                targets: tuple[str, ...], logs: Path, tries: int = 3) -> Case:
    case = Case("SIGKILL inside the stage, then `dvc repro`", stage)
    debris_before = set(find_debris(repo))
    fraction = rng.uniform(0.1, 0.9)
    for attempt in range(tries):  # a kill that lands after the command ended is retried earlier in it
        fresh_start(repo, reference, stage)
        trigger, waits_for = kill_trigger(repo, reference, stage, fraction / 2 ** attempt)
        p = start([DVC, "repro", "--force", "--single-item", stage], repo, logs / f"kill-{stage}.log")
        started = wait_for_command(p, stage_command_needle(reference, stage))
        t0 = time.perf_counter()
        if trigger is None:
            waits_for = f"{fraction * seconds / 2 ** attempt:.2f} s"
            time.sleep(fraction * seconds / 2 ** attempt)
        else:
            while p.poll() is None and not trigger():
                time.sleep(0.01)
        delay = time.perf_counter() - t0
        killed = p.poll() is None
        if killed:
            os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        if killed:
            break
    case.details = {"command_started_s": round(started, 2), "killed_after_start_s": round(delay, 2),
                    "kill_when": waits_for, "killed": killed, "attempts": attempt + 1,
                    "reference_command_s": round(seconds, 2)}
    outs = output_hashes(repo, reference, [stage])
    half = [path for path, h in outs.items() if h is not None and h != ref_hashes.get(path)]
    case.details["outputs_after_kill"] = {path: ("absent" if h is None else "complete" if h == ref_hashes.get(path)
                                                 else "HALF-WRITTEN") for path, h in outs.items()}
    case.details["debris_after_kill"] = find_debris(repo)
    # --no-run-cache: the interrupted stage must really run again (resume, clean up), not be restored from
    # DVC's run cache of the reference run (which would hide what our code does after a kill)
    rerun = sh([DVC, "repro", "--no-run-cache", *targets], repo)
    case.details["rerun_rc"] = rerun.returncode
    case.details["rerun_stages"] = re.findall(r"Running stage '([^']+)'", rerun.stdout)
    wrong = diff_against(reference, repo, ref_hashes) if rerun.returncode == 0 else [rerun.stdout[-500:]]
    debris = sorted(set(find_debris(repo)) - debris_before)
    if debris and rerun.returncode == 0:
        # DVC restored the outputs from its run cache, so the stage never ran to clear the temporaries the
        # killed writer left beside its output (.dvcignore keeps them out of every hash meanwhile); the
        # stage's next real run must remove them
        case.details["left_beside_after_rerun"] = debris
        sh([DVC, "repro", "--force", "--single-item", stage], repo)
        debris = sorted(set(find_debris(repo)) - debris_before)
        case.details["removed_by_the_stages_next_run"] = not debris
    lost = []
    if half:
        lost.append(f"half-written output in place after the kill: {half}")
    if rerun.returncode != 0:
        lost.append(f"rerun failed: {rerun.stderr.strip().splitlines()[-1:] or rerun.stdout[-300:]}")
    if wrong:
        lost.append(f"after the rerun: {wrong}")
    if debris:
        lost.append(f"debris left after the rerun: {debris}")
    case.survived, case.lost = not lost, "; ".join(lost)
    if not killed:
        case.lost = (case.lost + "; " if case.lost else "") + "(the stage finished before the kill landed)"
    return case


def concurrent_repro(repo: Path, stage: str, reference: dict, ref_hashes: dict, targets: tuple[str, ...],
                     logs: Path) -> Case:
    case = Case("a second `dvc repro` while one runs", stage)
    # pause the first run (its whole process group) while the second one tries, so the two meet whatever
    # the machine's speed; it holds its locks meanwhile and continues afterwards
    for _ in range(3):
        fresh_start(repo, reference, stage)
        first = start([DVC, "repro", "--force", "--single-item", stage], repo, logs / "concurrent-first.log")
        wait_for_command(first, stage_command_needle(reference, stage))
        try:
            os.killpg(first.pid, signal.SIGSTOP)
            break
        except ProcessLookupError:  # it finished before it could be paused: start it again
            first.wait()
    else:
        case.tried, case.lost = False, "the first run always finished before it could be paused"
        return case
    try:
        second = sh([DVC, "repro", *targets], repo, timeout=600)
        overlapped = first.poll() is None  # the first was still running when the second had answered
    finally:
        os.killpg(first.pid, signal.SIGCONT)
    rc = first.wait()
    text = second.stdout + second.stderr
    (logs / "concurrent-second.log").write_text(text)
    refused = second.returncode != 0 and any(m in text for m in LOCK_MESSAGES)
    if not overlapped and not refused:
        case.tried = False
    wrong = diff_against(reference, repo, ref_hashes, [stage]) if rc == 0 else ["first run failed"]
    message = [line for line in text.splitlines() if any(m in line for m in LOCK_MESSAGES)]
    case.details = {"second_rc": second.returncode, "second_message": (message or [""])[0][:160], "first_rc": rc,
                    "overlapped": overlapped}
    lost = ([] if refused else [f"the second run was not refused (rc {second.returncode})"]) + wrong
    case.survived, case.lost = not lost, "; ".join(lost)
    return case


@contextlib.contextmanager
def tmpfs(path: Path, size_bytes: int) -> Iterator[Path]:
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={max(size_bytes, 4096)}", "tmpfs", str(path)], check=True,
                   capture_output=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def remount(path: Path, size_bytes: int) -> None:
    subprocess.run(["mount", "-o", f"remount,size={size_bytes}", str(path)], check=True, capture_output=True)


def can_mount(scratch: Path) -> bool:
    if os.geteuid() != 0 or not shutil.which("mount"):
        return False
    probe = scratch / ".mount-probe"
    try:
        with tmpfs(probe, 1 << 20):
            return True
    except (subprocess.CalledProcessError, OSError):
        return False


def tree_size(path: Path) -> int:
    return sum(p.stat().st_size for p in ([path] if path.is_file() else path.rglob("*")) if p.is_file())


def _replace_arg(cmd: list[str], option: str, value: str) -> list[str]:
    i = cmd.index(option)
    return [*cmd[:i + 1], value, *cmd[i + 2:]]


def _one_line_error(p: subprocess.CompletedProcess) -> tuple[bool, str]:
    text = (p.stderr + p.stdout).strip()
    errors = [line for line in text.splitlines() if line.startswith("error:")]
    return (p.returncode != 0 and "Traceback" not in text and len(errors) == 1), (errors or text.splitlines()[-1:]
                                                                                   or [""])[0][:300]


def disk_full_output(repo: Path, reference: dict, stage: str, out_option: str, mnt: Path, logs: Path) -> Case:
    """The stage command writing its output folder onto a tmpfs that holds the previous output plus half."""
    case = Case("disk full while writing the output (tmpfs)", stage)
    cmd = reference[stage]["cmd"].split()
    ref_out = repo / cmd[cmd.index(out_option) + 1]
    size = tree_size(ref_out)
    with tmpfs(mnt, int(size * 1.5) + (1 << 16)):
        target = mnt / ref_out.name
        shutil.copytree(ref_out, target)
        before = content_hash(target)
        try:
            full = sh(_replace_arg(cmd, out_option, str(target)), repo, timeout=HANG_SECONDS)
        except subprocess.TimeoutExpired:
            subprocess.run(["pkill", "-9", "-f", f"--out {target}"], capture_output=True)
            full = subprocess.CompletedProcess([], -9, "", f"hung: no exit within {HANG_SECONDS} s")
        ok_error, message = _one_line_error(full)
        intact = content_hash(target) == before
        debris = [p.name for p in mnt.iterdir() if DEBRIS.search(p.name)]
        remount(mnt, size * 3 + (1 << 20))
        again = sh(_replace_arg(cmd, out_option, str(target)), repo)
        same = again.returncode == 0 and content_hash(target) == content_hash(ref_out)
    (logs / f"diskfull-{stage}.log").write_text(full.stdout + full.stderr + "\n---\n" + again.stdout + again.stderr)
    case.details = {"output_bytes": size, "tmpfs_bytes": int(size * 1.5) + (1 << 16), "rc": full.returncode,
                    "error": message, "rerun_rc": again.returncode}
    lost = ([] if ok_error else [f"not a one-line error (rc {full.returncode}): {message}"])
    lost += [] if intact else ["the previous output was changed"]
    lost += [f"debris: {debris}"] if debris else []
    lost += [] if same else [f"the rerun with space did not reproduce the output (rc {again.returncode})"]
    case.survived, case.lost = not lost, "; ".join(lost)
    return case


def disk_full_checkpoint(repo: Path, reference: dict, stage: str, mnt: Path, logs: Path) -> Case:
    """Training with its checkpoint folder on a tmpfs that fits one checkpoint but not the next write."""
    import torch

    case = Case("disk full while writing a checkpoint (tmpfs)", stage)
    cmd = reference[stage]["cmd"].split()
    ref_ckpt = repo / cmd[cmd.index("--checkpoints") + 1] / "last.pt"
    ref_model = repo / cmd[cmd.index("--out") + 1] / "model.pt"
    size = ref_ckpt.stat().st_size
    out = mnt.parent / f"{mnt.name}-model"
    with tmpfs(mnt, int(size * 1.5)):
        args = _replace_arg(_replace_arg(cmd, "--checkpoints", str(mnt)), "--out", str(out))
        args = _replace_arg(args, "--metrics", str(out / "train.json"))
        full = sh(args, repo)
        ok_error, message = _one_line_error(full)
        kept = mnt / "last.pt"
        kept_step = None
        if kept.is_file():
            with contextlib.suppress(Exception):
                kept_step = int(torch.load(kept, weights_only=True, map_location="cpu")["step"])
        debris = [p.name for p in mnt.iterdir() if DEBRIS.search(p.name)]
        remount(mnt, size * 4)
        again = sh(args, repo)
        metrics = json.loads((out / "train.json").read_text()) if (out / "train.json").is_file() else {}
    (logs / f"diskfull-{stage}.log").write_text(full.stdout + full.stderr + "\n---\n" + again.stdout + again.stderr)
    same = False
    if again.returncode == 0 and (out / "model.pt").is_file():
        a = torch.load(out / "model.pt", weights_only=True, map_location="cpu")
        b = torch.load(ref_model, weights_only=True, map_location="cpu")
        same = all(torch.equal(a["depth"][k], b["depth"][k]) for k in b["depth"])
    shutil.rmtree(out, ignore_errors=True)
    case.details = {"checkpoint_bytes": size, "tmpfs_bytes": int(size * 1.5), "rc": full.returncode,
                    "error": message, "kept_checkpoint_step": kept_step, "rerun_rc": again.returncode,
                    "resumed_from": metrics.get("resumed_from")}
    lost = ([] if ok_error else [f"not a one-line error (rc {full.returncode}): {message}"])
    lost += [] if kept_step else ["no loadable last checkpoint kept"]
    lost += [f"debris: {debris}"] if debris else []
    lost += [] if same else [f"the rerun with space did not end with the reference's weights (rc {again.returncode})"]
    case.survived, case.lost = not lost, "; ".join(lost)
    return case


def bad_input_cases(logs: Path) -> list[Case]:
    """The fuzz and divergence tests, run by pytest in this checkout; one row per test function."""
    xml = logs / "bad-input.xml"
    tests = ["tests/test_config_fuzz.py", "tests/test_reader_fuzz.py",
             "tests/test_train.py::test_divergence_stops_at_once_keeps_the_last_good_checkpoint_and_says_how_to_continue"]
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}",
                        *tests], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=1800)
    (logs / "bad-input.log").write_text(p.stdout + p.stderr)
    if not xml.is_file():
        return [Case("bad input (pytest)", " ".join(tests), survived=False, lost=p.stdout[-300:])]
    counts: dict[str, list[int]] = {}
    for tc in ET.parse(xml).getroot().iter("testcase"):
        name = f"{tc.get('classname', '').split('.')[-1]}::{tc.get('name', '').split('[')[0]}"
        ok = not any(child.tag in ("failure", "error") for child in tc)
        skipped = any(child.tag == "skipped" for child in tc)
        c = counts.setdefault(name, [0, 0, 0])
        c[0] += 1
        c[1] += ok and not skipped
        c[2] += skipped
    cases = []
    for name, (n, ok, skipped) in sorted(counts.items()):
        cases.append(Case("bad input / divergence (pytest)", name, survived=ok + skipped == n,
                          lost="" if ok + skipped == n else f"{n - ok - skipped} of {n} cases failed",
                          details={"cases": n, "passed": ok, "skipped": skipped}))
    return cases


# --------------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------------


def write_report(cases: list[Case], meta: dict, out: Path) -> None:
    lines = ["# Faults survived", "",
             f"Generated by `bench/faults.py{' --quick' if meta['quick'] else ''}` "
             f"({meta['cpus']} CPUs, {meta['seconds']:.0f} s in all), in a scratch copy of the checkout on the tiny "
             "world with micro GAN and training profiles (`MICRO_PARAMS`). Survived: the output is absent or "
             "complete (never half-written in place), a rerun reproduces the reference `dvc.lock` and outputs "
             "(timing fields aside), and no debris is left; for errors: one line, no traceback.", "",
             f"Survived {sum(c.survived for c in cases)} of {sum(c.tried for c in cases)} cases tried.", "",
             "| fault | stage / command | tried | survived | lost or left wrong | details |",
             "|---|---|---|---|---|---|"]
    for c in cases:
        details = ", ".join(f"{k} {json.dumps(v)}" for k, v in c.details.items()
                            if k in ("kill_when", "killed_after_start_s", "killed", "rerun_stages",
                                     "outputs_after_kill", "left_beside_after_rerun",
                                     "removed_by_the_stages_next_run", "error",
                                     "second_message", "kept_checkpoint_step", "resumed_from", "cases", "skipped"))
        lines.append(f"| {c.fault} | `{c.target}` | {'yes' if c.tried else 'no'} | "
                     f"{'yes' if c.survived else ('-' if not c.tried else '**no**')} | {c.lost or 'nothing'} | "
                     f"{details.replace('|', '/')} |")
    if meta.get("not_tried"):
        lines += ["", f"Not tried: {meta['not_tried']}"]
    lines += ["", f"Reference stage times (s): {json.dumps(meta['reference_seconds'])}", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help=f"the CI subset: up to {QUICK_TARGETS}: kill inside {QUICK_KILLS}, the lock, disk full")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill points")
    ap.add_argument("--stages", nargs="*", help="kill inside only these stages (default: all; --quick: a subset)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "faults.md")
    ap.add_argument("--json", type=Path, default=ROOT / "reports" / "faults.json")
    ap.add_argument("--keep", type=Path, help="build the scratch repository here and keep it")
    ap.add_argument("--kills-only", action="store_true",
                    help="only the reference run and the SIGKILL cases (with --stages: rerun some stages' kills)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rng = random.Random(args.seed)
    scratch = args.keep or Path(tempfile.mkdtemp(prefix="promptmono-faults-"))
    if args.keep:
        shutil.rmtree(scratch, ignore_errors=True)
        scratch.mkdir(parents=True)
    repo = make_scratch(scratch / "repo")
    logs = scratch / "logs"
    logs.mkdir()
    targets = QUICK_TARGETS if args.quick else ()
    cases: list[Case] = []
    try:
        print("reference run ...", flush=True)
        reference, ref_hashes, seconds = reference_run(repo, targets)
        print(f"  {len(seconds)} stages, {sum(seconds.values()):.0f} s", flush=True)
        kills = args.stages or (QUICK_KILLS if args.quick else list(seconds))
        for stage in kills:
            print(f"kill inside {stage} ...", flush=True)
            own = command_seconds(repo, reference, stage, seconds[stage])
            cases.append(kill_inside(repo, stage, reference, ref_hashes, own, rng, targets, logs))
            print(f"  survived: {cases[-1].survived} {cases[-1].lost}", flush=True)
            partial = {"quick": args.quick, "date": time.strftime("%Y-%m-%d"), "cpus": os.cpu_count(),
                       "seconds": time.perf_counter() - t0, "reference_seconds": {k: round(v, 1) for k, v in
                                                                                  seconds.items()},
                       "not_tried": "(run still in progress: the remaining cases follow)", "seed": args.seed}
            write_report(cases, partial, args.out)  # a report of the cases so far, should the run be stopped
            args.json.write_text(json.dumps({"meta": partial, "cases": [asdict(c) for c in cases]}, indent=2) + "\n")
        not_tried = ""
        if not args.kills_only:
            print("two dvc repro at once ...", flush=True)
            concurrent = QUICK_CONCURRENT if args.quick else CONCURRENT
            cases.append(concurrent_repro(repo, concurrent, reference, ref_hashes, targets, logs))
            disk_full = QUICK_DISK_FULL if args.quick else DISK_FULL
            if can_mount(scratch):
                mnt = scratch / "tmpfs"
                for stage, option in disk_full:
                    print(f"disk full in {stage} ...", flush=True)
                    cases.append(disk_full_output(repo, reference, stage, option, mnt, logs))
                if not args.quick:
                    print("disk full at a checkpoint write ...", flush=True)
                    cases.append(disk_full_checkpoint(repo, reference, "train@robotcar", mnt, logs))
            else:
                not_tried = "disk full (needs root and `mount -t tmpfs`)"
                cases += [Case("disk full (tmpfs)", s, tried=False) for s, _ in disk_full]
                if not args.quick:
                    cases.append(Case("disk full at a checkpoint write (tmpfs)", "train@robotcar", tried=False))
            if not args.quick:
                print("bad input (pytest) ...", flush=True)
                cases += bad_input_cases(logs)
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)
    meta = {"quick": args.quick, "date": time.strftime("%Y-%m-%d"), "cpus": os.cpu_count(),
            "seconds": time.perf_counter() - t0, "reference_seconds": {k: round(v, 1) for k, v in seconds.items()},
            "not_tried": not_tried, "seed": args.seed}
    write_report(cases, meta, args.out)
    args.json.write_text(json.dumps({"meta": meta, "cases": [asdict(c) for c in cases]}, indent=2) + "\n")
    print(args.out.read_text())
    return 0 if all(c.survived for c in cases if c.tried) else 1


if __name__ == "__main__":
    sys.exit(main())
