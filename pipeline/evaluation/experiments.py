"""One comparison table of DVC experiments (``promptmono report --exps``) from ``dvc exp show --json``.

Each experiment row shows the ablation switches (the params of paper Tables 1, 3 and 4) and the
headline metrics of every dataset's ``metrics/<dataset>.json`` (abs_rel and a1 per condition at each
cap), plus the two trivial baselines of the workspace, so a row is never read without its floor.

Seeds: the runs of one configuration with several training seeds are named ``<name>-s<seed>``
(:data:`SEED_SUFFIX`; ``<name>`` itself may be one of them), e.g. ``dvc exp run --queue -n t3-full-s1
-S train.seed=1``. :func:`seed_groups` gathers them (the seed is read from each run's ``train.seed``,
never from the name) and refuses a group whose runs differ in any other param or repeat a seed. A configuration
of one run has no training noise in the intervals of ``report --baseline`` (:mod:`pipeline.evaluation.paired`):
where the compared runs are single seeds, every label says so.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

#: params that define the ablation rows (Table 1 train data, Table 3, Table 4, pose and budget)
SWITCHES = ("train.data", "model.gcpa", "model.prompt", "model.cgpb", "loss.sd_weight", "loss.velocity_weight",
            "pose.source", "model.encoder_layers", "train.profile")
HEADLINE = ("abs_rel", "a1")
#: top-level entries of a metrics file that are not conditions
NOT_CONDITIONS = ("baselines", "model", "protocol", "scaling", "intervals", "pose", "stage_seconds")


def dvc_executable() -> str:
    """The ``dvc`` beside the running interpreter (the virtual environment's bin/, where installing this package
    put it, also when that folder is not on PATH), else the first on PATH."""
    beside = Path(sys.executable).parent / "dvc"
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    found = shutil.which("dvc")
    if found is None:
        raise RuntimeError(f"dvc not found beside {sys.executable} nor on PATH (pip install dvc, or pass a saved "
                           "`dvc exp show --json` output)")
    return found


def dvc_exp_show(extra: Iterable[str] = ()) -> list[dict]:
    """``dvc exp show --json`` (all branches' experiments) as parsed JSON."""
    out = subprocess.run([dvc_executable(), "exp", "show", "--json", *extra], capture_output=True, text=True)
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


#: an experiment named ``<configuration>-s<seed>`` is one seed's run of ``<configuration>``
SEED_SUFFIX = re.compile(r"^(?P<configuration>.+)-s(?P<seed>[0-9]+)$")
SEED_PARAM = "train.seed"


def configuration_of(name: str) -> str:
    """The configuration an experiment name is a run of: ``t3-full-s2`` -> ``t3-full``; other names as they are."""
    match = SEED_SUFFIX.match(name)
    return match["configuration"] if match else name


def flat_params(tree: Mapping, prefix: str = "") -> dict[str, Any]:
    """``{"a.b": value}`` of a nested params tree (an empty mapping is a value)."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flat_params(v, key + "."))
        else:
            out[key] = v
    return out


def check_seed_runs(name: str, runs: Sequence[dict]) -> None:
    """ValueError when the runs (rows with ``name`` and ``params``) of configuration ``name`` repeat a
    ``train.seed`` or differ in any other param."""
    seeds = [dotted_get(r["params"], SEED_PARAM) for r in runs]
    if len(set(map(str, seeds))) != len(seeds):
        raise ValueError(f"the runs of {name} ({', '.join(r['name'] for r in runs)}) repeat a {SEED_PARAM}: {seeds}")
    first = {k: v for k, v in flat_params(runs[0]["params"]).items() if k != SEED_PARAM}
    for run in runs[1:]:
        other = {k: v for k, v in flat_params(run["params"]).items() if k != SEED_PARAM}
        differ = sorted(k for k in set(first) | set(other) if first.get(k) != other.get(k))
        if differ:
            raise ValueError(f"{run['name']} is a run of {name} but differs from {runs[0]['name']} in more than "
                             f"{SEED_PARAM}: {', '.join(differ[:5])}")


def seed_groups(rows: Sequence[dict]) -> dict[str, list[dict]]:
    """Configuration name -> its runs (rows with ``name`` and ``params``), in the rows' order (module docstring),
    each group checked by :func:`check_seed_runs`."""
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(configuration_of(str(row["name"])), []).append(row)
    for name, runs in groups.items():
        check_seed_runs(name, runs)
    return groups


def seeded_table(tables: Mapping[Any, Any]):
    """One per-image table of several runs: ``{seed: table}`` concatenated with a ``seed`` column."""
    import pandas as pd

    return pd.concat([t.assign(seed=seed) for seed, t in tables.items()], ignore_index=True)


def with_clusters(table, clusters: Mapping[str, Any] | None, source: str):
    """``table`` with a ``cluster`` column: its own when it has one, else from ``clusters`` (frame id -> label,
    e.g. :func:`pipeline.evaluation.clusters.read_frame_clusters`); ValueError naming ``source`` when neither
    labels every image."""
    if "cluster" in table.columns:
        return table
    if clusters is None:
        raise ValueError(f"{source} has no `cluster` column (evaluate writes it; this table predates it) and no "
                         "frames table to label its test images was given")
    ids = table["frame_id"].astype(str)
    missing = sorted(set(ids) - set(map(str, clusters)))
    if missing:
        raise ValueError(f"{source} has no `cluster` column and the frames table labels none of {len(missing)} of "
                         f"its test images (e.g. {missing[0]}): not the frames it was evaluated on")
    labels = {str(k): v for k, v in clusters.items()}
    return table.assign(cluster=[labels[i] for i in ids])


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
