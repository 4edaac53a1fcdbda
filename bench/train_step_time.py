"""Training step time of the depth network: Monodepth2 baseline decoder vs GCPA (vs PGM+PIM).

One full PromptMono training step (siamese pass, 4-scale photometric loss with warping, L_sd,
smoothness, backward, Adam) on random images with a fixed pose, CPU, in one process. For each size
(192x96 and 512x256 by default) and each decoder the step is run ``--warmup`` times, then timed
``--repeats`` times; the median is reported with the ratio to the baseline (goal: GCPA <= 1.10x).

    .venv/bin/python bench/train_step_time.py [--batch 8] [--threads 2] [--repeats 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pipeline.config import LossConfig, ModelConfig, PoseConfig  # noqa: E402
from pipeline.models.depth_net import DepthNet  # noqa: E402
from pipeline.models.pose import PoseNet  # noqa: E402
from pipeline.train.step import training_losses  # noqa: E402

VARIANTS = {
    "baseline": ModelConfig(gcpa=False),
    "gcpa": ModelConfig(),
    "pgm_pim": ModelConfig(prompt="pgm_pim"),
}


def make_batch(batch: int, width: int, height: int, gen: torch.Generator) -> dict:
    easy = torch.rand(batch, 3, 3, height, width, generator=gen)
    k = torch.eye(4).repeat(batch, 1, 1)
    k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2] = 0.77 * width, 1.54 * height, width / 2, height / 2
    poses = torch.eye(4, dtype=torch.float64).repeat(batch, 3, 1, 1)
    poses[:, 1, 2, 3], poses[:, 2, 2, 3] = -0.5, 0.5
    return {"hard": torch.rand(batch, 3, height, width, generator=gen), "easy_aug": easy, "easy": easy, "K": k,
            "inv_K": torch.linalg.inv(k), "T_world_cam": poses, "translated": torch.arange(batch) % 2 == 0,
            "translation_m": torch.full((batch, 2), 0.5)}


def time_variant(cfg: ModelConfig, batch: dict, pose_source: str, warmup: int, repeats: int) -> dict:
    torch.manual_seed(0)
    net = DepthNet(cfg)
    pose = PoseNet(PoseConfig()) if pose_source == "learned" else None
    params = list(net.parameters()) + (list(pose.parameters()) if pose else [])
    opt = torch.optim.Adam(params, lr=1e-4)
    times = []
    for i in range(warmup + repeats):
        t0 = time.perf_counter()
        out = training_losses(batch, net, pose, cfg, LossConfig(), pose_source)
        opt.zero_grad()
        out.loss.backward()
        opt.step()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    times.sort()
    return {"median_s": times[len(times) // 2], "min_s": times[0], "params": sum(p.numel() for p in net.parameters())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--sizes", default="192x96,512x256", help="comma-separated WxH")
    ap.add_argument("--variants", default="baseline,gcpa", help="of " + ",".join(VARIANTS))
    ap.add_argument("--pose", default="gt", choices=["gt", "learned"], help="gt: no pose net in the step")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "train_step_time.json")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()
    results = []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        batch = make_batch(args.batch, w, h, torch.Generator().manual_seed(0))
        base = None
        for name in args.variants.split(","):
            r = time_variant(VARIANTS[name], batch, args.pose, args.warmup, args.repeats)
            base = r["median_s"] if name == "baseline" else base
            r |= {"size": [w, h], "variant": name, "images_per_s": round(args.batch / r["median_s"], 2)}
            r["ratio_to_baseline"] = round(r["median_s"] / base, 3) if base else None
            results.append(r)
            print(f"{w}x{h} {name:9s} {r['median_s']:.3f} s/step (min {r['min_s']:.3f})  "
                  f"{r['images_per_s']:.1f} img/s  x{r['ratio_to_baseline']}  {r['params']:,} params", flush=True)
    record = {"batch": args.batch, "threads": args.threads, "pose": args.pose, "repeats": args.repeats,
              "torch": torch.__version__, "machine": platform.processor() or platform.machine(),
              "load_before": load_before, "load_after": os.getloadavg(), "results": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
