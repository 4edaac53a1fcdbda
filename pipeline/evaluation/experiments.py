"""One comparison table of DVC experiments (``promptmono report --exps``) from ``dvc exp show --json``.

Each experiment row shows the ablation switches (the params of paper Tables 1, 3 and 4) and the
headline metrics of every dataset's ``metrics/<dataset>.json`` (abs_rel and a1 per condition at each
cap), plus the two trivial baselines of the workspace, so a row is never read without its floor.
"""

from __future__ import annotations

import json
import subprocess
from typing import Any, Iterable

#: params that define the ablation rows (Table 1 train data, Table 3, Table 4, pose and budget)
SWITCHES = ("train.data", "model.gcpa", "model.prompt", "model.cgpb", "loss.sd_weight", "loss.velocity_weight",
            "pose.source", "model.encoder_layers", "train.profile")
HEADLINE = ("abs_rel", "a1")
#: top-level entries of a metrics file that are not conditions
NOT_CONDITIONS = ("baselines", "model", "protocol", "scaling", "intervals", "pose", "stage_seconds")


def dvc_exp_show(extra: Iterable[str] = ()) -> list[dict]:
    """``dvc exp show --json`` (all branches' experiments) as parsed JSON."""
    out = subprocess.run(["dvc", "exp", "show", "--json", *extra], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"dvc exp show failed: {out.stderr.strip()[-500:]}")
    return json.loads(out.stdout or "[]")


def per_image_table(rev: str, path: str):
    """The per-image CSV ``path`` as committed in experiment ``rev`` (the file itself for ``workspace``),
    a DataFrame; None when that commit has no such file."""
    import io
    from pathlib import Path

    import pandas as pd

    if rev == "workspace":
        return pd.read_csv(path) if Path(path).is_file() else None
    out = subprocess.run(["git", "show", f"{rev}:{path}"], capture_output=True, text=True)
    if out.returncode != 0:
        return None
    return pd.read_csv(io.StringIO(out.stdout))


def dotted_get(tree: dict, dotted: str) -> Any:
    """``tree['a']['b']`` for ``'a.b'``; None when a part is missing."""
    node: Any = tree
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _rows_of(entry: dict) -> list[dict]:
    rows = []
    data = entry.get("data") or {}
    if data:
        rows.append({"rev": entry.get("rev"), "name": entry.get("name") or entry.get("rev"), "data": data})
    for exp in entry.get("experiments") or []:
        for rev in exp.get("revs") or []:
            rows += _rows_of(rev)
    return rows


def experiment_rows(show: list[dict]) -> list[dict]:
    """Flatten ``dvc exp show --json`` into rows of {name, params, metrics by file}."""
    rows = []
    for entry in show:
        for row in _rows_of(entry):
            data = row["data"]
            params = ((data.get("params") or {}).get("params.yaml") or {}).get("data") or {}
            metrics = {path: (m or {}).get("data") or {} for path, m in (data.get("metrics") or {}).items()}
            rows.append({"name": row["name"], "rev": row["rev"], "params": params, "metrics": metrics})
    return rows


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3f}"
    return "" if v is None else str(v)


def _metric_columns(rows: list[dict]) -> list[tuple[str, str, str, str]]:
    """(file, condition, cap, metric) present in any row, in a stable order."""
    cols = []
    for row in rows:
        for path, tree in sorted(row["metrics"].items()):
            if not path.startswith("metrics/") or path.count("/") != 1:
                continue
            for cond, caps in tree.items():
                if cond in NOT_CONDITIONS or not isinstance(caps, dict):
                    continue
                for cap, vals in caps.items():
                    if not isinstance(vals, dict) or cap in ("counts", "ci"):
                        continue
                    for m in HEADLINE:
                        key = (path, cond, cap, m)
                        if m in vals and key not in cols:
                            cols.append(key)
    return cols


def comparison_markdown(rows: list[dict]) -> str:
    """The table: one row per experiment (switches + headline metrics) and one per trivial baseline."""
    cols = _metric_columns(rows)
    head = ["experiment", *SWITCHES, *(f"{p.split('/')[-1][:-5]} {c} {cap} {m}" for p, c, cap, m in cols)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        vals = [row["name"], *(_fmt(dotted_get(row["params"], s)) for s in SWITCHES)]
        vals += [_fmt(dotted_get(row["metrics"].get(p, {}), f"{c}.{cap}.{m}")) for p, c, cap, m in cols]
        lines.append("| " + " | ".join(vals) + " |")
    workspace = next((r for r in rows if r["rev"] == "workspace"), rows[0] if rows else None)
    if workspace is not None:
        for base in ("flat", "mean_depth"):
            vals = [f"baseline: {base} (median-scaled)", *([""] * len(SWITCHES))]
            vals += [_fmt(dotted_get(workspace["metrics"].get(p, {}), f"baselines.{base}.{c}.{cap}.{m}"))
                     for p, c, cap, m in cols]
            lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"
