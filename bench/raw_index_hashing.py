"""What DVC hashes before an extraction: the raw root ("before") or the raw-tree index ("after").

    .venv/bin/python bench/raw_index_hashing.py      # ~5 min on 2 CPU cores; reports/raw_index_hashing.{md,json}

In a scratch copy of this checkout (a fresh git + DVC repository, its own DVC cache and site cache) on the
default synthetic world: ``dvc repro synth``, then for each variant of ``dvc.yaml``

* **before**: ``extract_robotcar`` / ``extract_nuscenes`` depend on ``${extract.*.root}`` (DVC md5s every raw
  file);
* **after** (this checkout): they depend on ``data/interim/*.index.json`` written by ``raw_index_*``
  (``always_changed``: a few seconds of stat + hashing of the small files on every repro);

``dvc repro`` of the two extraction stages (their commands' own time subtracted: what is left is DVC's
hashing, caching and bookkeeping), then ``dvc status`` of the two stages with a cold site cache (DVC's
per-file hash memory deleted: what a first status costs) and warm (median of three). The raw tree's size is
reported beside: on real data the "before" hashing grows with it (~300 GB for nuScenes trainval), the
"after" one with the number of files only.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DVC = str(BIN / "dvc")
STAGES = ("extract_robotcar", "extract_nuscenes")
BEFORE_DEPS = {"data/interim/robotcar.index.json": "${extract.robotcar.root}",
               "data/interim/nuscenes.index.json": "${extract.nuscenes.root}"}


def _env() -> dict:
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", DVC_NO_ANALYTICS="1",
               GIT_AUTHOR_NAME="bench", GIT_AUTHOR_EMAIL="bench@localhost", GIT_COMMITTER_NAME="bench",
               GIT_COMMITTER_EMAIL="bench@localhost")
    env.pop("PYTHONPATH", None)
    return env


def sh(args: list[str], cwd: Path) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    p = subprocess.run(args, cwd=cwd, env=_env(), capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    return seconds, p


def make_scratch(dst: Path) -> Path:
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True,
                            check=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    (dst / "dvc.lock").unlink(missing_ok=True)
    for args in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "scratch"]):
        sh(args, dst)
    sh([DVC, "config", "--local", "core.site_cache_dir", str(dst / ".site-cache")], dst)
    return dst


def tree_size(path: Path) -> tuple[int, int]:
    files = [p for p in path.rglob("*") if p.is_file()]
    return len(files), sum(p.stat().st_size for p in files)


def command_seconds(repo: Path) -> float:
    """The extraction commands' own wall time (their --metrics stage_seconds)."""
    total = 0.0
    for name in ("robotcar", "nuscenes"):
        total += json.loads((repo / "metrics" / "extract" / f"{name}.json").read_text())["stage_seconds"]
    return total


def measure(repo: Path, variant: str) -> dict:
    repro_s, _ = sh([DVC, "repro", *STAGES], repo)
    commands = command_seconds(repo)
    shutil.rmtree(repo / ".site-cache", ignore_errors=True)
    cold, _ = sh([DVC, "status", *STAGES], repo)
    warm = statistics.median(sh([DVC, "status", *STAGES], repo)[0] for _ in range(3))
    return {"variant": variant, "repro_seconds": round(repro_s, 2), "command_seconds": round(commands, 2),
            "dvc_overhead_seconds": round(repro_s - commands, 2), "status_cold_seconds": round(cold, 2),
            "status_warm_seconds": round(warm, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "raw_index_hashing.md")
    ap.add_argument("--json", type=Path, default=ROOT / "reports" / "raw_index_hashing.json")
    args = ap.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="promptmono-rawindex-"))
    try:
        repo = make_scratch(scratch / "repo")
        print("render (dvc repro synth) ...", flush=True)
        render_s, _ = sh([DVC, "repro", "synth"], repo)
        raw = {name: tree_size(repo / "data" / "raw" / "synthetic" / name) for name in ("robotcar", "nuscenes")}
        print("after: extraction on the index ...", flush=True)
        after = measure(repo, "after (index deps)")
        text = (repo / "dvc.yaml").read_text()
        for new, old in BEFORE_DEPS.items():  # in the extraction stage's deps (the index stage lists it as its out)
            stage = text.index(f"  extract_{Path(new).name.split('.')[0]}:\n")
            text = text[:stage] + text[stage:].replace(f"      - {new}\n", f"      - {old}\n", 1)
        (repo / "dvc.yaml").write_text(text)
        print("before: extraction on the raw root ...", flush=True)
        before = measure(repo, "before (raw root deps)")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    meta = {"date": time.strftime("%Y-%m-%d"), "cpus": os.cpu_count(), "render_seconds": round(render_s, 1),
            "raw_files": {k: v[0] for k, v in raw.items()}, "raw_bytes": {k: v[1] for k, v in raw.items()}}
    rows = [before, after]
    args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    lines = ["# What DVC hashes before an extraction", "",
             f"Generated by `bench/raw_index_hashing.py` ({meta['cpus']} CPUs), default synthetic "
             f"world: RobotCar {raw['robotcar'][0]} files ({raw['robotcar'][1] / 1e6:.0f} MB), nuScenes "
             f"{raw['nuscenes'][0]} files ({raw['nuscenes'][1] / 1e6:.0f} MB). `dvc repro` of `extract_robotcar` + "
             "`extract_nuscenes` (DVC overhead = wall time minus the two commands' own), then `dvc status` of the "
             "two stages with DVC's site cache deleted (cold) and warm (median of 3).", "",
             "| variant | repro s | commands s | DVC overhead s | status cold s | status warm s |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['variant']} | {r['repro_seconds']} | {r['command_seconds']} | {r['dvc_overhead_seconds']} | "
              f"{r['status_cold_seconds']} | {r['status_warm_seconds']} |" for r in rows]
    lines += ["", "On real data the raw root is not a DVC output: before, DVC md5s all of it (~300 GB for nuScenes "
              "trainval) on the first status or repro; after, it hashes the camera models / tables and the index "
              "stages stat the image and LiDAR folders."]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
