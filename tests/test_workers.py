"""pipeline.utils.workers: spawned workers whose death is an error, never a hang.

``multiprocessing.Pool`` waits for ever when a worker exits abruptly (a full disk during RobotCar extraction
hung that way); the cases below each run in a subprocess with a time limit, so a regression fails instead of
hanging the suite.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pipeline.utils.workers import WorkerDied, map_unordered

REPO = Path(__file__).resolve().parents[1]


def _run(code: str, tmp_path: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``code`` as a script file (its functions live in ``__main__``, which spawned workers re-import from it)."""
    script = tmp_path / "job.py"
    script.write_text("import os, signal, sys\nfrom pipeline.utils.workers import WorkerDied, map_unordered\n"
                      + textwrap.dedent(code))
    return subprocess.run([sys.executable, str(script)], cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONPATH": str(REPO)})


def test_results_match_a_serial_map_for_any_chunk_size(tmp_path):
    p = _run("""
        def square(x):
            return x * x
        if __name__ == "__main__":
            for chunk in (1, 3, 50):
                got = sorted(map_unordered(square, range(23), 2, what="squares", chunksize=chunk))
                assert got == [x * x for x in range(23)], (chunk, got)
            assert list(map_unordered(square, [], 2, what="nothing")) == []
            print("ok")
    """, tmp_path)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


def test_an_error_in_a_task_is_raised_unchanged(tmp_path):
    p = _run("""
        def picky(x):
            if x == 5:
                raise OSError(28, "No space left on device", f"/out/{x}.png")
            return x
        if __name__ == "__main__":
            try:
                list(map_unordered(picky, range(40), 2, what="picky", chunksize=2))
            except OSError as e:
                print(e.errno, e.filename)
    """, tmp_path)
    assert p.returncode == 0 and p.stdout.strip() == "28 /out/5.png", p.stderr


@pytest.mark.parametrize("death", ["os._exit(3)", "os.kill(os.getpid(), signal.SIGKILL)"])
def test_a_worker_that_dies_raises_worker_died_instead_of_hanging(death, tmp_path):
    p = _run(f"""
        def fragile(x):
            if x == 7:
                {death}
            return x
        if __name__ == "__main__":
            seen = []
            try:
                for x in map_unordered(fragile, range(30), 2, what="the fragile job"):
                    seen.append(x)
            except WorkerDied as e:
                print(e)
            print("before", 0 in seen)
    """, tmp_path, timeout=60)
    assert p.returncode == 0, p.stderr
    assert "a worker process of the fragile job died" in p.stdout and "--workers 1" in p.stdout
    assert "before True" in p.stdout  # the tasks before the fatal one ran: the workers did start


def test_a_failing_initializer_is_an_error_not_a_hang(tmp_path):
    p = _run("""
        def init(fail):
            if fail:
                raise RuntimeError("cannot start")
        def ident(x):
            return x
        if __name__ == "__main__":
            got = map_unordered(ident, range(4), 2, what="init job", initializer=init, initargs=(False,))
            assert sorted(got) == [0, 1, 2, 3]
            try:
                list(map_unordered(ident, range(4), 2, what="init job", initializer=init, initargs=(True,)))
            except WorkerDied as e:
                print("died")
    """, tmp_path, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "died", p.stderr


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="workers"):
        list(map_unordered(abs, [1], 0, what="x"))
    with pytest.raises(ValueError, match="chunksize"):
        list(map_unordered(abs, [1], 1, what="x", chunksize=0))


def test_cli_reports_a_dead_worker_on_a_full_disk_as_no_space(monkeypatch, capsys, tmp_path):
    import stages.cli as cli

    def dying_app(**_):
        raise WorkerDied("a worker process of RobotCar extraction died without reporting an error")

    monkeypatch.setattr(cli, "app", dying_app)
    out = str(tmp_path / "interim")
    monkeypatch.setattr(cli, "_free_bytes", lambda path: 0)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["extract", "robotcar", "--out", out])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 1 and len(err.splitlines()) == 1
    assert err.startswith("error: no space left on the device writing " + out) and "worker process died" in err
    # with space left, the worker's own message is the error
    monkeypatch.setattr(cli, "_free_bytes", lambda path: 1 << 30)
    with pytest.raises(SystemExit):
        cli.main(["extract", "robotcar", "--out", out])
    err = capsys.readouterr().err.strip()
    assert err == "error: a worker process of RobotCar extraction died without reporting an error"
