"""Training speed beside a busy process: solo vs beside ``python -c "while True: pass"``, per thread setting.

    .venv/bin/python bench/contention.py [--settings auto,2,1,2:passive] [--steps 8] [--rounds 3]
        [--variant full] [--out bench/results/contention.json]

A setting is a ``train.threads`` value (``auto``, a count, or ``null`` for torch's default), optionally with
``:passive`` (``OMP_WAIT_POLICY=PASSIVE`` in the environment of the training process) or ``:spin=N``
(``GOMP_SPINCOUNT=N``: how long an OpenMP thread spins at a barrier before it sleeps). Each measurement is a
fresh worker process that applies the setting the way ``promptmono train`` does
(:func:`pipeline.train.threads.ThreadPolicy`, re-checked every ``--recheck-s`` seconds), builds the depth net
and a random 192x96 batch of 8 (as ``bench/train_step_ab.py``), takes one warm-up step and times ``--steps``
training steps (losses, backward, Adam). Rounds alternate solo and beside-busy runs of every setting
back-to-back, so all see the same background load.

Reported per setting: median seconds per step solo and beside the busy process, ``kept`` = solo time /
beside time (the share of its solo speed a run keeps; the goal is >= 0.6), ``solo_vs_first`` = the first
setting's solo time / this one's (what the setting costs or gains when alone), the thread counts the runs
used, and the load average at each measurement.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BUSY = "while True: pass"


def worker(args) -> None:
    sys.path.insert(0, str(REPO))
    import torch

    from bench.train_step_ab import make_batch, variant_configs
    from pipeline.models.depth_net import DepthNet
    from pipeline.train.step import training_losses
    from pipeline.train.threads import ThreadPolicy, parse_threads

    policy = ThreadPolicy(parse_threads(args.threads), recheck_seconds=args.recheck_s)
    policy.start(0)
    model_cfg, loss_cfg = variant_configs(args.variant)
    torch.manual_seed(0)
    net = DepthNet(model_cfg)
    optimizer = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=1e-4)
    batch = make_batch(8, 192, 96)
    times, counts = [], []
    for i in range(args.steps + 1):
        policy.step(i)
        t0 = time.perf_counter()
        out = training_losses(batch, net, None, model_cfg, loss_cfg, "gt", torch.Generator().manual_seed(i))
        optimizer.zero_grad(set_to_none=True)
        out.loss.backward()
        optimizer.step()
        if i:  # the first step warms up
            times.append(time.perf_counter() - t0)
            counts.append(torch.get_num_threads())
    print(json.dumps({"step_s": times, "threads": counts}))


def measure(setting: str, args, busy: bool) -> dict:
    threads, _, flag = setting.partition(":")
    env = os.environ | {"PYTHONPATH": str(REPO)}
    if flag == "passive":
        env["OMP_WAIT_POLICY"] = "PASSIVE"
    elif flag.startswith("spin="):
        env["GOMP_SPINCOUNT"] = flag.removeprefix("spin=")
    elif flag:
        raise SystemExit(f"unknown setting flag {flag!r} in {setting!r} (passive | spin=N)")
    hog = subprocess.Popen([sys.executable, "-c", BUSY]) if busy else None
    try:
        if hog is not None:
            time.sleep(1.0)  # the busy process is running before training starts (as a user's would be)
        load = os.getloadavg()[0]
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--threads", threads, "--steps",
               str(args.steps), "--variant", args.variant, "--recheck-s", str(args.recheck_s)]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    out = json.loads(done.stdout.strip().splitlines()[-1])
    return {"median_step_s": statistics.median(out["step_s"]), "threads": sorted(set(out["threads"])),
            "load_1min": load}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--threads", default="auto", help=argparse.SUPPRESS)
    ap.add_argument("--settings", default="auto,2,1,2:passive")
    ap.add_argument("--variant", default="full", choices=["baseline", "full"])
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--recheck-s", type=float, default=30.0)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "contention.json")
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    settings = args.settings.split(",")
    runs: dict[str, dict[str, list]] = {s: {"solo": [], "busy": []} for s in settings}
    for r in range(args.rounds):
        for setting in settings if r % 2 == 0 else settings[::-1]:
            for busy in (False, True) if r % 2 == 0 else (True, False):
                m = measure(setting, args, busy)
                runs[setting]["busy" if busy else "solo"].append(m)
                print(f"round {r + 1} {setting:>10s} {'beside busy' if busy else 'solo':11s} "
                      f"{m['median_step_s']:.3f} s/step  threads {m['threads']}  load {m['load_1min']:.2f}", flush=True)
    results = []
    first_solo = None
    for setting in settings:
        solo = statistics.median(m["median_step_s"] for m in runs[setting]["solo"])
        busy = statistics.median(m["median_step_s"] for m in runs[setting]["busy"])
        first_solo = first_solo or solo
        results.append({"setting": setting, "solo_s_per_step": round(solo, 3), "busy_s_per_step": round(busy, 3),
                        "kept": round(solo / busy, 3), "solo_vs_first": round(first_solo / solo, 3),
                        "runs": runs[setting]})
        print(f"{setting:>10s}: solo {solo:.3f} s/step, beside busy {busy:.3f} s/step: keeps {solo / busy:.0%}; "
              f"alone x{first_solo / solo:.2f} of {settings[0]}", flush=True)
    record = {"cpus": os.cpu_count(), "affinity": len(os.sched_getaffinity(0)), "steps": args.steps,
              "rounds": args.rounds, "variant": args.variant, "machine": platform.processor() or platform.machine(),
              "results": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
