"""Plain-text tables of evaluation metrics (what `make demo` prints at the end)."""

from __future__ import annotations

METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
NOT_CONDITIONS = ("baselines", "model", "protocol", "scaling", "notes", "pose", "intervals", "prompt",
                  "test_time_translation")
#: how the header names a model without a prompt module (the baseline decoder, Monodepth2 weights)
NO_PROMPT_MODULE = "none (baseline decoder)"
#: entries of a condition block that are not a cap's metrics
NOT_CAPS = ("counts", "ci")


def depth_table(name: str, metrics: dict) -> str:
    """Rows condition x cap with the seven metrics and abs_rel's bootstrap interval (when the file has one),
    then the trivial baselines' abs_rel: the flat map and the mean GT depth of the other clusters (stretches /
    scenes) of the condition, both median-scaled ("-": not scored, e.g. a condition of one cluster)."""
    head = (f"{'condition':<11} {'cap':>4} " + " ".join(f"{m:>8}" for m in METRICS)
            + f"  {'abs_rel 95% CI':>16}   flat abs_rel  mean abs_rel")
    model = metrics.get("model") or {}
    shown = {**model, "prompt_module": model.get("prompt_module") or NO_PROMPT_MODULE} if model else {}
    desc = ", ".join(f"{k} {shown[k]}" for k in ("prompt_module", "pose_source", "train_data", "profile", "steps")
                     if k in shown)
    lines = [f"== {name} ({desc}) ==" if desc else f"== {name} ==", head]
    base = metrics.get("baselines") or {}
    for cond, caps in metrics.items():
        if cond in NOT_CONDITIONS or not isinstance(caps, dict):
            continue
        for cap, vals in caps.items():
            if cap in NOT_CAPS or not isinstance(vals, dict):
                continue
            row = f"{cond:<11} {cap:>4} " + " ".join(f"{vals.get(m, float('nan')):8.3f}" for m in METRICS)
            ci = ((caps.get("ci") or {}).get(cap) or {}).get("abs_rel")
            row += f"  {f'[{ci[0]:.3f}, {ci[1]:.3f}]' if ci else '-':>16}"
            flat = ((base.get("flat") or {}).get(cond) or {}).get(cap, {}).get("abs_rel")
            mean = ((base.get("mean_depth") or {}).get(cond) or {}).get(cap, {}).get("abs_rel")
            row += f"   {_cell(flat)}  {_cell(mean)}"
            lines.append(row)
    return "\n".join(lines)


def _cell(value: float | None) -> str:
    return f"{'-':>12}" if value is None else f"{value:12.3f}"


def stage_timings(lock: dict, read_json) -> list[tuple[str, float | None]]:
    """``(stage, stage_seconds)`` per stage of a parsed ``dvc.lock``, in its order, from the metric JSON
    files each stage lists among its outputs (``read_json(path) -> dict | None``). A stage whose metric
    files hold no ``stage_seconds`` gets None."""
    rows = []
    for name, stage in (lock.get("stages") or {}).items():
        seconds = None
        for out in stage.get("outs") or []:
            path = str(out.get("path", ""))
            if path.endswith(".json"):
                doc = read_json(path)
                if isinstance(doc, dict) and isinstance(doc.get("stage_seconds"), (int, float)):
                    seconds = float(doc["stage_seconds"])
        rows.append((name, seconds))
    return rows


def timings_table(rows: list[tuple[str, float | None]]) -> str:
    """The `make demo` table of stage wall times (and their sum)."""
    width = max([len(name) for name, _ in rows] + [len("total (inside the stages)")])
    lines = [f"{'stage'.ljust(width)}  seconds", f"{'-' * width}  -------"]
    for name, seconds in rows:
        lines.append(f"{name.ljust(width)}  {'-' if seconds is None else f'{seconds:7.1f}'}")
    total = sum(s for _, s in rows if s is not None)
    lines.append(f"{'total (inside the stages)'.ljust(width)}  {total:7.1f}")
    return "\n".join(lines)
