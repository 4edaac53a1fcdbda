"""Plot the learned-pose diagnostics of training runs from their dvclive folders.

    .venv/bin/python bench/selfsup_curves.py --out reports/bench_selfsup_curves.png LABEL=RUN_OUT_DIR ...

RUN_OUT_DIR is a `promptmono train --out` folder (it holds dvclive/plots/metrics/{pose,depth,automask,loss}).
One panel per diagnostic: |t| predicted / true, translation direction cosine, rotation error, median depth,
the share of pixels the auto-mask keeps, the photometric loss and L_sd at scale 0, the shares of scale-0
pixels whose sigmoid is saturated at either bound, the velocity term and its weight, and the translation
error on the training batches. Also writes the last value
of every curve as JSON beside the PNG.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PANELS = (
    ("pose/translation_error_pct", "translation error, % of the step (training batches)", "linear"),
    ("pose/translation_ratio", "|t| predicted / true", "log"),
    ("pose/translation_cosine", "translation direction cosine", "linear"),
    ("pose/rotation_error_deg", "rotation error (deg)", "linear"),
    ("depth/median", "median depth (model units)", "log"),
    ("automask/reprojection_fraction", "share of pixels the auto-mask keeps", "linear"),
    ("loss/photometric/0", "photometric loss, scale 0", "linear"),
    ("loss/distillation/0", "L_sd, scale 0 (absent: L_sd off)", "log"),
    ("depth/saturated_far", "share of scale-0 pixels saturated far", "linear"),
    ("depth/saturated_near", "share of scale-0 pixels saturated near", "linear"),
    ("loss/velocity", "velocity term (absent: off)", "log"),
    ("loss/velocity_weight", "velocity weight in the loss (absent: not logged)", "linear"),
)


def read_curve(run: Path, key: str) -> tuple[np.ndarray, np.ndarray] | None:
    path = run / "dvclive" / "plots" / "metrics" / f"{key}.tsv"
    if not path.is_file():
        return None
    rows = [line.split("\t") for line in path.read_text().splitlines()[1:] if line.strip()]
    return np.array([float(r[0]) for r in rows]), np.array([float(r[-1]) for r in rows])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="LABEL=RUN_OUT_DIR")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    runs = [(r.split("=", 1)[0], Path(r.split("=", 1)[1])) for r in args.runs]
    fig, axes = plt.subplots(2, 6, figsize=(28, 7.5))
    last: dict[str, dict[str, float]] = {}
    for ax, (key, title, scale) in zip(axes.ravel(), PANELS):
        for i, (label, run) in enumerate(runs):
            curve = read_curve(run, key)
            if curve is None:
                continue
            ax.plot(*curve, label=label, color=f"C{i}")  # one colour per run in every panel
            last.setdefault(label, {})[key] = float(curve[1][-1])
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("step")
        ax.set_yscale(scale)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    args.out.with_suffix(".json").write_text(json.dumps(last, indent=2, sort_keys=True) + "\n")
    print(json.dumps(last, indent=2, sort_keys=True))


if __name__ == "__main__":
    main()
