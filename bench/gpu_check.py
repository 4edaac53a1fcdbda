"""The prepared GPU check of the training step (run it when a GPU is lent; it is not a test).

1. Parity: one batch through the depth net on CPU (float32) and on CUDA (float32, TF32 off), then the
   full training loss on both (the batched photometric loss: one warp call for every scale and source, the
   box-filter autograd function of pipeline/losses/ssim.py) and its gradient with respect to the hard
   image; max abs differences of the disparities and the loss, relative difference of the gradient.
2. Throughput: 50 training steps at 512x256, batch 16, bf16 autocast + channels_last, for the
   baseline decoder and for GCPA (and PGM+PIM with --variants): images/s over the last 40 steps and
   peak CUDA memory; with ``--compile`` also each variant through ``torch.compile`` (not a training option:
   on 2 CPU cores it gave nothing, bench/train_step_ab.py; the first steps, which compile, are outside the
   timing and reported as ``warmup_s``).

    python bench/gpu_check.py [--steps 50] [--batch 16] [--size 512x256] [--compile]
        [--out bench/results/gpu_check.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.train_step_time import VARIANTS, make_batch  # noqa: E402
from pipeline.config import LossConfig  # noqa: E402
from pipeline.models.depth_net import DepthNet, to_channels_last  # noqa: E402
from pipeline.train.step import training_losses  # noqa: E402


def parity(width: int, height: int) -> dict:
    torch.backends.cuda.matmul.allow_tf32 = False
    torch.backends.cudnn.allow_tf32 = False
    cfg = VARIANTS["gcpa"]
    torch.manual_seed(0)
    net = DepthNet(cfg).eval()
    batch = make_batch(2, width, height, torch.Generator().manual_seed(0))
    with torch.no_grad():
        cpu = net(batch["hard"])[0]
    cpu_loss, cpu_grad = _loss_and_image_gradient(net, batch, cfg)
    gnet = net.cuda()
    gbatch = {k: v.cuda() for k, v in batch.items()}
    with torch.no_grad():
        gpu = gnet(gbatch["hard"])[0].cpu()
    gpu_loss, gpu_grad = _loss_and_image_gradient(gnet, gbatch, cfg)
    return {"disp_max_abs_diff": float((cpu - gpu).abs().max()), "loss_cpu": float(cpu_loss),
            "loss_gpu": float(gpu_loss), "loss_abs_diff": float((cpu_loss - gpu_loss).abs()),
            "image_grad_rel_diff": float((cpu_grad - gpu_grad.cpu()).norm() / cpu_grad.norm())}


def _loss_and_image_gradient(net, batch: dict, cfg) -> tuple[torch.Tensor, torch.Tensor]:
    """The training loss of an eval-mode net (fixed BatchNorm) and its gradient with respect to the hard image."""
    hard = batch["hard"].clone().requires_grad_(True)
    loss = training_losses(batch | {"hard": hard}, net, None, cfg, LossConfig(), "gt",
                           torch.Generator(device=hard.device).manual_seed(0)).loss
    (grad,) = torch.autograd.grad(loss, hard)
    return loss.detach().cpu(), grad.detach()


def throughput(name: str, width: int, height: int, batch_size: int, steps: int, compile_net: bool = False) -> dict:
    cfg = VARIANTS[name]
    torch.manual_seed(0)
    net = to_channels_last(DepthNet(cfg).cuda())
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=1e-4)
    train_net = torch.compile(net) if compile_net else net
    batch = {k: v.cuda() for k, v in make_batch(batch_size, width, height, torch.Generator().manual_seed(0)).items()}
    batch["hard"] = batch["hard"].contiguous(memory_format=torch.channels_last)
    torch.cuda.reset_peak_memory_stats()
    warm = min(10, steps // 5)
    t_start = time.perf_counter()
    for i in range(steps):
        if i == warm:
            torch.cuda.synchronize()
            t0 = time.perf_counter()
        with torch.autocast("cuda", dtype=torch.bfloat16):
            out = training_losses(batch, train_net, None, cfg, LossConfig(), "gt", easy_net=train_net)
        opt.zero_grad(set_to_none=True)
        out.loss.backward()
        opt.step()
    torch.cuda.synchronize()
    seconds = time.perf_counter() - t0
    return {"variant": name, "compiled": compile_net, "images_per_s": round(batch_size * (steps - warm) / seconds, 1),
            "step_ms": round(1000 * seconds / (steps - warm), 1), "warmup_s": round(t0 - t_start, 1),
            "peak_memory_gib": round(torch.cuda.max_memory_allocated() / 2**30, 2),
            "final_loss": float(out.loss)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--size", default="512x256")
    ap.add_argument("--variants", default="baseline,gcpa")
    ap.add_argument("--compile", action="store_true", help="also time each variant through torch.compile")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "gpu_check.json")
    args = ap.parse_args()
    if not torch.cuda.is_available():
        raise SystemExit("gpu_check: CUDA is not available on this machine")
    w, h = (int(v) for v in args.size.split("x"))
    record = {"device": torch.cuda.get_device_name(), "torch": torch.__version__, "size": [w, h],
              "batch": args.batch, "steps": args.steps, "parity": parity(w, h)}
    print(json.dumps(record["parity"]), flush=True)
    record["throughput"] = []
    for name in args.variants.split(","):
        for compile_net in (False, True) if args.compile else (False,):
            r = throughput(name, w, h, args.batch, args.steps, compile_net)
            print(json.dumps(r), flush=True)
            record["throughput"].append(r)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
