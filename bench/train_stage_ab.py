"""End-to-end ``promptmono train`` A/B: this checkout's stage against an older checkout's, alternating.

    git worktree add /tmp/old <commit>
    .venv/bin/python bench/train_stage_ab.py --old /tmp/old --frames data/interim/robotcar \\
        --pairs data/pairs/robotcar.parquet [--profile bench] [--rounds 2] [--set KEY=VALUE ...] [--new-set ...]

Each round runs the train stage of both checkouts back-to-back (order alternating between rounds), each with
its own code and params.yaml (and the ``--set`` overrides; ``--new-set`` only for this one), from this
repository's root on the same frames and pair manifest, with fresh output and checkpoint folders (nothing
resumed). Reported per round and as medians: the command's wall time (process start to exit: imports, data
loading, every step, checkpoints, the final write), the run's own ``train_seconds`` (the step loop),
the speed-up old / new, the largest difference between the old and the new run's final depth weights, and
between each new run's and the first new run's (0 when the runs are bit-identical: same thread counts).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_stage(checkout: Path, args, overrides: list[str], out: Path) -> dict:
    # the checkout's own `promptmono` and params.yaml, run from this repository's root (manifests hold paths
    # relative to it)
    launch = f"import sys; sys.path.insert(0, {str(checkout)!r}); from stages.cli import main; main()"
    cmd = [sys.executable, "-c", launch, "train", "--dataset", args.dataset, "--frames", str(args.frames),
           "--pairs", str(args.pairs), "--out", str(out / "model"), "--checkpoints", str(out / "ckpt"),
           "--metrics", str(out / "metrics.json"), "--params", str(checkout / "params.yaml"),
           "--set", f"train.profile={args.profile}"]
    for o in overrides:
        cmd += ["--set", o]
    env = os.environ | {"PYTHONPATH": str(checkout)}
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=REPO, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    metrics = json.loads((out / "metrics.json").read_text())
    return {"wall_s": round(wall, 1), "train_seconds": metrics["train_seconds"], "steps": metrics["steps"],
            "threads": metrics.get("threads"), "load_1min": load, "model": str(out / "model" / "model.pt")}


def weights_difference(a: str, b: str) -> float:
    import torch

    da, db = torch.load(a, map_location="cpu")["depth"], torch.load(b, map_location="cpu")["depth"]
    return max(float((da[k].double() - db[k].double()).abs().max()) for k in da if da[k].is_floating_point())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--dataset", default="robotcar")
    ap.add_argument("--frames", type=Path, required=True)
    ap.add_argument("--pairs", type=Path, required=True)
    ap.add_argument("--profile", default="bench")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="both sides")
    ap.add_argument("--new-set", dest="new_overrides", action="append", default=[], help="this checkout only")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "train_stage_ab.json")
    args = ap.parse_args()
    sides = {"old": (args.old.resolve(), args.overrides), "new": (REPO, args.overrides + args.new_overrides)}
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
                checkout, overrides = sides[name]
                m = run_stage(checkout, args, overrides, Path(tmp) / f"{name}{r}")
                runs[name].append(m)
                print(f"round {r + 1} {name}: {m['wall_s']} s wall, {m['train_seconds']} s of steps ({m['steps']}), "
                      f"threads {m['threads']}, load {m['load_1min']:.2f}", flush=True)
            runs["new"][-1]["max_abs_weight_diff_to_old"] = weights_difference(runs["old"][-1]["model"],
                                                                                runs["new"][-1]["model"])
            runs["new"][-1]["max_abs_weight_diff_to_first_new"] = weights_difference(runs["new"][0]["model"],
                                                                                      runs["new"][-1]["model"])
    summary = {}
    for key in ("wall_s", "train_seconds"):
        old = statistics.median(m[key] for m in runs["old"])
        new = statistics.median(m[key] for m in runs["new"])
        summary[key] = {"old": old, "new": new, "speedup": round(old / new, 3),
                        "speedup_per_round": [round(o[key] / n[key], 3) for o, n in zip(runs["old"], runs["new"])]}
        print(f"{key}: old {old} s, new {new} s: x{old / new:.2f}")
    record = {"old": str(args.old), "profile": args.profile, "overrides": args.overrides,
              "new_overrides": args.new_overrides, "rounds": args.rounds, "cpus": os.cpu_count(),
              "summary": summary, "runs": runs}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
