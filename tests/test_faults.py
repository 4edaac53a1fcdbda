"""The CI subset of the fault benchmark (bench/faults.py --quick): SIGKILL inside extraction during `dvc repro`,
two `dvc repro` at once (the render holds the lock), and, where the machine lets us mount a tmpfs (root), a full
disk during RobotCar extraction. (Training's SIGKILL resume: tests/test_train.py; every stage: the full
benchmark.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_quick_faults_are_survived(tmp_path):
    out, js = tmp_path / "faults.md", tmp_path / "faults.json"
    p = subprocess.run([sys.executable, str(REPO / "bench" / "faults.py"), "--quick", "--out", str(out),
                        "--json", str(js)], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert js.is_file(), p.stdout[-3000:] + p.stderr[-3000:]
    cases = json.loads(js.read_text())["cases"]
    tried = [c for c in cases if c["tried"]]
    kills = [c for c in tried if c["fault"].startswith("SIGKILL")]
    assert len(kills) == 1 and all(c["details"]["killed"] for c in kills), kills
    lock = [c for c in cases if "while one runs" in c["fault"]]
    assert len(lock) == 1 and lock[0]["tried"] and lock[0]["details"]["overlapped"], (lock, p.stdout[-2000:])
    assert lock[0]["details"]["second_message"], lock
    full = [c for c in cases if c["fault"].startswith("disk full")]
    assert len(full) == 1 and full[0]["target"] == "extract_robotcar", full
    if full[0]["tried"]:  # root only; a hang is reported as rc -9 and "hung" by the benchmark
        assert full[0]["details"]["rc"] == 1 and "no space left" in full[0]["details"]["error"], full
    failed = [(c["fault"], c["target"], c["lost"]) for c in tried if not c["survived"]]
    assert not failed, failed
    assert p.returncode == 0, p.stdout[-3000:]
