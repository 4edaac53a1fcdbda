"""Where a training step's CPU time goes: torch's profiler over full steps, grouped into kinds of work.

    .venv/bin/python bench/train_step_profile.py [--variants baseline,full] [--threads 1] [--steps 3]
        [--batch 8] [--size 192x96] [--out FILE]

The step of ``bench/train_step_time.py`` (siamese pass, 4-scale photometric loss with warping, L_sd for
``full``, smoothness, backward, Adam) on a random batch, after two warm-up steps. Every aten op's *self* CPU
time is summed into a kind (:data:`KINDS`, matched on the op's name in order; the rest is ``other``), and
the top ops are listed. The shares say what a float32-exact speed-up can reach: convolutions run in oneDNN
and are left as they are by every change that keeps the losses and gradients equal, so the step cannot get
faster than ``1 / (1 - share of everything else)`` without changing them. One thread by default: the shares
are then free of thread scheduling; pass ``--threads 2`` for the training configuration.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from train_step_time import make_batch  # noqa: E402

from pipeline.config import LossConfig, ModelConfig  # noqa: E402
from pipeline.models.depth_net import DepthNet  # noqa: E402
from pipeline.train.step import training_losses  # noqa: E402

VARIANTS = {
    "baseline": (ModelConfig(gcpa=False), LossConfig(sd_weight=0)),
    "full": (ModelConfig(), LossConfig()),
}

#: (kind, substrings of aten op names), first match wins
KINDS = (
    ("convolution (oneDNN, forward + backward)", ("convolution", "conv2d", "mkldnn")),
    ("batch norm", ("batch_norm",)),
    ("padding and pooling", ("pad", "pool")),
    ("sampling and resizing (warps, upsampling)", ("grid_sampler", "upsample", "interpolate")),
    ("matrix products (attention, projection)", ("bmm", "mm", "matmul", "linear", "baddbmm")),
    ("elementwise and reductions (losses, activations)",
     ("mul", "div", "add", "sub", "neg", "abs", "sqrt", "exp", "log", "pow", "clamp", "where", "min", "max", "sum",
      "mean", "elu", "relu", "sigmoid", "softmax", "norm", "lerp", "addcdiv", "addcmul", "fill", "zero", "mse",
      "l1", "gt", "lt", "ge", "le", "eq", "ne", "rsub", "reciprocal")),
    ("memory (copies, allocation, views)", ("copy", "empty", "clone", "contiguous", "cat", "stack", "view",
                                            "reshape", "permute", "transpose", "expand", "index", "slice", "select",
                                            "to", "as_strided", "unsqueeze", "squeeze", "flip", "narrow", "split")),
    ("random numbers", ("normal", "uniform", "rand", "bernoulli")),
)


def kind_of(op: str) -> str:
    name = op.removeprefix("aten::")
    for kind, needles in KINDS:
        if any(n in name for n in needles):
            return kind
    return "other"


def profile_variant(name: str, batch: dict, steps: int) -> dict:
    model_cfg, loss_cfg = VARIANTS[name]
    torch.manual_seed(0)
    net = DepthNet(model_cfg)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)

    def step() -> None:
        out = training_losses(batch, net, None, model_cfg, loss_cfg, "gt")
        opt.zero_grad()
        out.loss.backward()
        opt.step()

    for _ in range(2):
        step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    ops = [(e.key, e.self_cpu_time_total / 1e6) for e in prof.key_averages() if e.key.startswith("aten::")]
    total = sum(s for _, s in ops)
    kinds: dict[str, float] = {}
    for op, seconds in ops:
        kinds[kind_of(op)] = kinds.get(kind_of(op), 0.0) + seconds
    top = sorted(ops, key=lambda o: -o[1])[:15]
    conv = kinds.get(KINDS[0][0], 0.0)
    return {
        "variant": name,
        "aten_self_seconds_per_step": round(total / steps, 4),
        "kinds": {k: round(v / total, 4) for k, v in sorted(kinds.items(), key=lambda kv: -kv[1])},
        "top_ops": [{"op": op, "share": round(s / total, 4)} for op, s in top],
        "exact_speedup_bound": round(total / conv, 2) if conv else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", default="baseline,full", help="of " + ",".join(VARIANTS))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--size", default="192x96", help="WxH")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "train_step_profile.json")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    w, h = (int(v) for v in args.size.split("x"))
    batch = make_batch(args.batch, w, h, torch.Generator().manual_seed(0))
    load_before = os.getloadavg()
    results = []
    for name in args.variants.split(","):
        r = profile_variant(name, batch, args.steps)
        results.append(r)
        print(f"{name}: {r['aten_self_seconds_per_step']:.3f} s of aten ops per step ({args.threads} thread(s)); "
              f"float32-exact bound x{r['exact_speedup_bound']}")
        for kind, share in r["kinds"].items():
            print(f"  {share:6.1%}  {kind}")
    record = {"batch": args.batch, "size": [w, h], "threads": args.threads, "steps": args.steps,
              "torch": torch.__version__, "machine": platform.processor() or platform.machine(),
              "load_before": load_before, "load_after": os.getloadavg(), "results": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
