"""Training step A/B: this checkout's step against an older checkout's, alternating, with equality checks.

    git worktree add /tmp/old <commit>
    .venv/bin/python bench/train_step_ab.py --old /tmp/old [--variants baseline,full] [--threads 2]
        [--rounds 7] [--steps 3] [--new-options channels_last,compile,bf16] [--out FILE]

Each side is a worker process that imports ``pipeline`` from its own checkout (the new one: this
repository) and holds its net, optimiser and batch; the driver alternates them, ``--steps`` training steps
(losses, backward, Adam) per turn, ``--rounds`` turns each, so both see the same machine load. Reported
per variant: median seconds per step (wall clock and process CPU time), the median of the per-round ratios
old / new (the speed-up; > 1 is faster), the first turn's time (with ``compile`` it holds the compilation)
and the load average before and after.

Equality (before any timing): both sides start from the same weights (the old side's initial state_dict,
loaded by the new side) and compute one step on the same batch with the same identity-noise generator;
reported: the relative difference of the total loss (``--loss-rtol``, 1e-5) and of the gradient over all
parameters together (``--grad-rtol``, 1e-4), the largest per-parameter difference, and every parameter whose
new gradient is farther from a float64 run of the new code than 3x the old float32 gradient is (see
:func:`relative_differences`: a near-cancelling bias gradient is only good to ~1e-2 in float32 itself).

Variants: ``baseline`` (Monodepth2 decoder, no L_sd: loss.sd_weight 0) and ``full`` (GCPA and L_sd on,
the default params). ``--new-options`` switch on, for the new side only: ``bf16`` (the bf16 autocast of
``train.cpu_bf16``), ``channels_last`` (the memory format ``train.cpu_bf16`` trains in), ``compile``
(``torch.compile`` of the depth net; not a training option). Their differences are reported like the
float32 ones; the equality verdicts are for float32.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import nullcontext
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OPTIONS = ("channels_last", "compile", "bf16")


# ---------------------------------------------------------------------------------------------------------
# worker side (runs with the checkout's root first on sys.path)
# ---------------------------------------------------------------------------------------------------------


def make_batch(batch: int, width: int, height: int, seed: int = 0) -> dict:
    """A random batch in the layout of pipeline.train.dataset (random images, a fixed forward motion)."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    easy = torch.rand(batch, 3, 3, height, width, generator=gen)
    k = torch.eye(4).repeat(batch, 1, 1)
    k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2] = 0.77 * width, 1.54 * height, width / 2, height / 2
    poses = torch.eye(4, dtype=torch.float64).repeat(batch, 3, 1, 1)
    poses[:, 1, 2, 3], poses[:, 2, 2, 3] = -0.5, 0.5
    return {"hard": torch.rand(batch, 3, height, width, generator=gen), "easy_aug": easy * 0.9 + 0.05,
            "easy": easy, "K": k, "inv_K": torch.linalg.inv(k), "T_world_cam": poses,
            "translated": torch.arange(batch) % 2 == 0, "translation_m": torch.full((batch, 2), 0.5)}


def variant_configs(name: str):
    from pipeline.config import LossConfig, ModelConfig

    if name == "baseline":
        return ModelConfig(gcpa=False), LossConfig(sd_weight=0.0)
    if name == "full":
        return ModelConfig(), LossConfig()
    raise SystemExit(f"unknown variant {name!r} (baseline | full)")


class Worker:
    """One side of the comparison: a net, its optimiser and a batch, stepped on request."""

    def __init__(self, variant: str, threads: int, size: tuple[int, int], batch: int, options: list[str],
                 state_path: str, save_state: bool) -> None:
        import torch

        from pipeline.models.depth_net import DepthNet

        torch.set_num_threads(threads)
        self.torch = torch
        self.model_cfg, self.loss_cfg = variant_configs(variant)
        torch.manual_seed(0)
        self.net = DepthNet(self.model_cfg)
        if save_state:
            torch.save(self.net.state_dict(), state_path)
        else:
            self.net.load_state_dict(torch.load(state_path))
        self.batch = make_batch(batch, *size)
        self.options = options
        self.train_net = self.net
        if "channels_last" in options:
            from pipeline.models.depth_net import to_channels_last

            to_channels_last(self.net)
            self.batch["hard"] = self.batch["hard"].contiguous(memory_format=torch.channels_last)
        if "compile" in options:
            self.train_net = torch.compile(self.net)
        self.optimizer = torch.optim.Adam([p for p in self.net.parameters() if p.requires_grad], lr=1e-4)
        self.steps = 0

    def losses(self, net=None, batch=None):
        from pipeline.train.step import training_losses

        torch = self.torch
        net = self.train_net if net is None else net
        batch = self.batch if batch is None else batch
        autocast = torch.autocast("cpu", dtype=torch.bfloat16) if "bf16" in self.options else nullcontext()
        gen = torch.Generator().manual_seed(self.steps)
        with autocast:
            return training_losses(batch, net, None, self.model_cfg, self.loss_cfg, "gt", gen, easy_net=net)

    def check(self, float64: bool = False) -> dict:
        """Loss and gradients of one step (none applied); ``float64``: of a float64 copy of the net and batch
        (the reference the float32 rounding of either side is measured against)."""
        import copy

        torch = self.torch
        net, train_net, batch = self.net, self.train_net, self.batch
        if float64:
            net = train_net = copy.deepcopy(self.net).double()
            batch = {k: v.double() if v.dtype == torch.float32 else v for k, v in batch.items()}
        out = self.losses(train_net, batch)
        out.loss.backward()
        grads = {n: p.grad.detach().double() for n, p in net.named_parameters() if p.grad is not None}
        self.optimizer.zero_grad(set_to_none=True)
        return {"loss": float(out.loss.detach()), "logs": out.logs, "grads": grads}

    def time(self, n: int) -> dict:
        walls, cpus = [], []
        for _ in range(n):
            t0, c0 = time.perf_counter(), time.process_time()
            out = self.losses()
            self.optimizer.zero_grad(set_to_none=True)
            out.loss.backward()
            self.optimizer.step()
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            self.steps += 1
        return {"wall": walls, "cpu": cpus}


def worker_main(root: str) -> None:
    sys.path.insert(0, root)
    channel_out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # library prints go to stderr; stdout carries the pickled replies only
    channel_in = sys.stdin.buffer
    worker = None
    while True:
        kind, arg = pickle.load(channel_in)
        if kind == "setup":
            worker = Worker(**arg)
            reply = {"params": sum(p.numel() for p in worker.net.parameters())}
        elif kind == "check":
            reply = worker.check(float64=bool(arg))
        elif kind == "time":
            reply = worker.time(arg)
        else:
            return
        pickle.dump(reply, channel_out)
        channel_out.flush()


# ---------------------------------------------------------------------------------------------------------
# driver side
# ---------------------------------------------------------------------------------------------------------


class Side:
    """A worker process running ``root``'s code."""

    def __init__(self, root: Path) -> None:
        env = os.environ | {"PYTHONPATH": str(root)}
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker", str(root)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)

    def ask(self, kind: str, arg=None):
        pickle.dump((kind, arg), self.proc.stdin)
        self.proc.stdin.flush()
        return pickle.load(self.proc.stdout)

    def close(self) -> None:
        pickle.dump(("quit", None), self.proc.stdin)
        self.proc.stdin.flush()
        self.proc.wait(timeout=60)


def relative_differences(old: dict, new: dict, reference: dict) -> dict:
    """How far the new side's loss and gradients are from the old side's, with the float32 noise floor.

    ``grad_rel_diff`` is the global ``|g_new - g_old| / |g_old|`` over every parameter's gradient together;
    per parameter, ``|g_new - g_old| / |g_old|`` can be large where a gradient is a near-cancelling sum (a
    bias behind a BatchNorm), so each is also measured against the float64 ``reference``: the new gradient
    should be no farther from it than the old float32 one is (``floor``), give or take a factor 3."""
    import torch

    def norm(t):
        return float(torch.linalg.vector_norm(t))

    loss_rel = abs(new["loss"] - old["loss"]) / max(abs(old["loss"]), 1e-30)
    names = sorted(old["grads"])
    missing = [n for n in names if n not in new["grads"]]
    shared = [n for n in names if n in new["grads"]]
    flat_old = torch.cat([old["grads"][n].flatten() for n in shared])
    flat_new = torch.cat([new["grads"][n].flatten() for n in shared])
    per_param, beyond_floor = {}, []
    for n in shared:
        g_old, g_new, g_ref = old["grads"][n], new["grads"][n], reference["grads"][n]
        per_param[n] = norm(g_new - g_old) / max(norm(g_old), 1e-30)
        floor, err = norm(g_old - g_ref), norm(g_new - g_ref)
        if err > max(3 * floor, 1e-4 * norm(g_ref)):
            beyond_floor.append({"param": n, "new_vs_float64": err / max(norm(g_ref), 1e-30),
                                 "old_vs_float64": floor / max(norm(g_ref), 1e-30)})
    worst = max(per_param, key=per_param.get)
    return {"loss_old": old["loss"], "loss_new": new["loss"], "loss_float64": reference["loss"],
            "loss_rel_diff": loss_rel, "grad_rel_diff": norm(flat_new - flat_old) / norm(flat_old),
            "grad_rel_diff_max_param": per_param[worst], "grad_worst_param": worst,
            "worst_param_old_vs_float64": norm(old["grads"][worst] - reference["grads"][worst])
            / max(norm(reference["grads"][worst]), 1e-30),
            "params_beyond_float32_floor": beyond_floor, "grad_params": len(shared), "missing_grads": missing}


def compare_variant(args, variant: str, state_path: str) -> dict:
    common = {"variant": variant, "threads": args.threads, "size": args.size, "batch": args.batch,
              "state_path": state_path}
    old, new = Side(args.old), Side(REPO)
    try:
        old.ask("setup", common | {"options": [], "save_state": True})
        new.ask("setup", common | {"options": args.new_options, "save_state": False})
        t0 = time.perf_counter()
        equality = relative_differences(old.ask("check"), new.ask("check"), new.ask("check", True))
        equality["check_seconds"] = round(time.perf_counter() - t0, 1)
        loss_ok = equality["loss_rel_diff"] <= args.loss_rtol
        grad_ok = (not equality["missing_grads"] and equality["grad_rel_diff"] <= args.grad_rtol
                   and not equality["params_beyond_float32_floor"])
        equality |= {"loss_within_rtol": loss_ok, "grads_within_rtol": grad_ok}
        print(f"{variant}: loss rel diff {equality['loss_rel_diff']:.2e}, gradient rel diff "
              f"{equality['grad_rel_diff']:.2e} (largest per parameter {equality['grad_rel_diff_max_param']:.2e}, "
              f"{equality['grad_worst_param']}, whose float32 error is {equality['worst_param_old_vs_float64']:.2e}); "
              f"{len(equality['params_beyond_float32_floor'])} parameters beyond the float32 floor", flush=True)
        first = {"old": old.ask("time", 1), "new": new.ask("time", 1)}  # the new side's first step compiles
        turns: dict[str, list[dict]] = {"old": [], "new": []}
        loads = [os.getloadavg()]
        for r in range(args.rounds):
            order = (("old", old), ("new", new)) if r % 2 == 0 else (("new", new), ("old", old))
            for name, side in order:
                turns[name].append(side.ask("time", args.steps))
            loads.append(os.getloadavg())
            o, n = (statistics.median(turns[k][-1]["wall"]) for k in ("old", "new"))
            print(f"  round {r + 1}: old {o:.3f} s/step, new {n:.3f} s/step, x{o / n:.2f}  load {loads[-1][0]:.2f}",
                  flush=True)
    finally:
        old.close()
        new.close()
    return {"variant": variant, "equality": equality, **timing_summary(turns, first),
            "load_1min": [lo[0] for lo in loads]}


def timing_summary(turns: dict, first: dict) -> dict:
    out = {}
    if not turns["old"]:  # --rounds 0: the equality check alone
        return out
    for clock in ("wall", "cpu"):
        per_round = {k: [statistics.median(t[clock]) for t in v] for k, v in turns.items()}
        ratios = [o / n for o, n in zip(per_round["old"], per_round["new"])]
        out[clock] = {"old_median_s": round(statistics.median(per_round["old"]), 4),
                      "new_median_s": round(statistics.median(per_round["new"]), 4),
                      "speedup_median": round(statistics.median(ratios), 3),
                      "speedup_per_round": [round(r, 3) for r in ratios]}
    out["first_step_s"] = {k: round(v["wall"][0], 2) for k, v in first.items()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--old", type=Path, help="checkout of the code to compare against (git worktree)")
    ap.add_argument("--variants", default="baseline,full")
    ap.add_argument("--size", default="192x96", help="WxH")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=3, help="steps per turn")
    ap.add_argument("--new-options", default="", help="comma-separated, of " + ",".join(OPTIONS))
    ap.add_argument("--loss-rtol", type=float, default=1e-5)
    ap.add_argument("--grad-rtol", type=float, default=1e-4)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "train_step_ab.json")
    args = ap.parse_args()
    if args.worker:
        worker_main(args.worker)
        return
    if args.old is None:
        raise SystemExit("--old CHECKOUT is required")
    args.size = tuple(int(v) for v in args.size.split("x"))
    args.new_options = [o for o in args.new_options.split(",") if o]
    unknown = set(args.new_options) - set(OPTIONS)
    if unknown:
        raise SystemExit(f"unknown --new-options {sorted(unknown)} (of {', '.join(OPTIONS)})")
    record = {"old": str(args.old), "new_options": args.new_options, "size": list(args.size), "batch": args.batch,
              "threads": args.threads, "rounds": args.rounds, "steps_per_turn": args.steps,
              "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
              "load_before": os.getloadavg(), "results": []}
    with tempfile.TemporaryDirectory() as tmp:
        for variant in args.variants.split(","):
            r = compare_variant(args, variant, str(Path(tmp) / f"{variant}.pt"))
            record["results"].append(r)
            if "wall" in r:
                print(f"{variant}: speed-up x{r['wall']['speedup_median']} wall, x{r['cpu']['speedup_median']} CPU "
                      f"time (old {r['wall']['old_median_s']:.3f} s/step, new {r['wall']['new_median_s']:.3f} s/step)",
                      flush=True)
    record["load_after"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
