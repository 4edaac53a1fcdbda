"""Plain-text tables of evaluation metrics (what `make demo` prints at the end)."""

from __future__ import annotations

from typing import Sequence

from pipeline.evaluation.testset import is_translated

METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
NOT_CONDITIONS = ("baselines", "model", "protocol", "scaling", "notes", "pose", "intervals", "prompt",
                  "test_time_translation", "translated_day_test")
#: how the header names a model without a prompt module (the baseline decoder, Monodepth2 weights)
NO_PROMPT_MODULE = "none (baseline decoder)"
#: entries of a condition block that are not a cap's metrics
NOT_CAPS = ("counts", "ci")
#: what a stage without a figure shows in a table
NOT_RUN = "not run"
#: the narrowest condition column of the depth table
CONDITION_WIDTH = 11
#: the depth table's line under a table with translated conditions (pipeline.evaluation.translated)
TRANSLATED_LINE = ("*_translated: the day test frames translated to that condition by its GAN (G_A), scored on "
                   "their day GT")


def depth_table(name: str, metrics: dict) -> str:
    """Rows condition x cap with the seven metrics and abs_rel's bootstrap interval (when the file has one),
    then the trivial baselines' abs_rel: the flat map and the mean GT depth of the other clusters (stretches /
    scenes) of the condition, both median-scaled ("-": not scored, e.g. a condition of one cluster). Translated
    conditions (``night_translated``) are rows like the others, with a line saying what they are."""
    conditions = [c for c, v in metrics.items() if c not in NOT_CONDITIONS and isinstance(v, dict)]
    width = max([CONDITION_WIDTH] + [len(c) for c in conditions])
    head = (f"{'condition':<{width}} {'cap':>4} " + " ".join(f"{m:>8}" for m in METRICS)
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
            row = f"{cond:<{width}} {cap:>4} " + " ".join(f"{vals.get(m, float('nan')):8.3f}" for m in METRICS)
            ci = ((caps.get("ci") or {}).get(cap) or {}).get("abs_rel")
            row += f"  {f'[{ci[0]:.3f}, {ci[1]:.3f}]' if ci else '-':>16}"
            flat = ((base.get("flat") or {}).get(cond) or {}).get(cap, {}).get("abs_rel")
            mean = ((base.get("mean_depth") or {}).get(cond) or {}).get(cap, {}).get("abs_rel")
            row += f"   {_cell(flat)}  {_cell(mean)}"
            lines.append(row)
    if any(is_translated(c) for c in conditions):
        lines.append(TRANSLATED_LINE)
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


def timings_table(rows: list[tuple[str, float | None]], not_run: Sequence[str] = ()) -> str:
    """The `make demo` table of stage wall times (and their sum): ``-`` for a stage without ``stage_seconds``,
    ``not run`` for the stages of ``not_run`` (in dvc.yaml, not in dvc.lock)."""
    width = max([len(name) for name, _ in rows] + [len(n) for n in not_run] + [len("total (inside the stages)")])
    lines = [f"{'stage'.ljust(width)}  seconds", f"{'-' * width}  -------"]
    for name, seconds in rows:
        lines.append(f"{name.ljust(width)}  {'-' if seconds is None else f'{seconds:7.1f}'}")
    lines += [f"{name.ljust(width)}  {NOT_RUN}" for name in not_run]
    total = sum(s for _, s in rows if s is not None)
    lines.append(f"{'total (inside the stages)'.ljust(width)}  {total:7.1f}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# Markdown tables of the other stages' metrics (the README's generated figures, `promptmono readme`)
# --------------------------------------------------------------------------------------------------

#: the held-out image statistics of metrics/gan/<key>.json shown per GAN (docs/synthetic_world.md defines them)
GAN_STATISTICS = (("hist_w1", "hist W1"), ("luma_gap", "mean luma gap"), ("saturation_gap", "saturation gap"))


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _before_after(heldout: dict, statistic: str) -> str:
    """``before → after (floor)`` of one held-out statistic: day-clear vs the real target, translated day vs
    the real target, and the target's own train images vs its test images."""
    before, after, floor = (heldout[k][statistic] for k in ("before", "after", "floor"))
    return f"{before:.3f} → **{after:.3f}** ({floor:.3f})"


def gan_table(gans: list[tuple[str, dict | None]]) -> str:
    """Per GAN ``(key, metrics/gan/<key>.json or None)``: the held-out statistics before → after (floor),
    the training iterations and the seconds of its training loop and of its whole stage."""
    header = ["GAN", *(f"{title} before → after (floor)" for _, title in GAN_STATISTICS), "iterations",
              "train s", "stage s"]
    rows = []
    for key, doc in gans:
        if doc is None:
            rows.append([key, *([NOT_RUN] * (len(header) - 1))])
            continue
        rows.append([key, *(_before_after(doc["heldout"], s) for s, _ in GAN_STATISTICS), str(doc["images_seen"]),
                     f"{doc['train_seconds']:.1f}", f"{doc['stage_seconds']:.1f}"])
    return markdown_table(header, rows)


def _score_cells(block: dict) -> list[str]:
    """MAE of identity / histogram match / the GAN and the GAN's and histogram match's skill, one direction."""
    mae = " / ".join(f"{block[k]['mae']:.3f}" for k in ("identity", "histogram_match", "translator"))
    skill = block["mae_skill"]
    return [str(block["frames"]), mae, f"**{skill['translator']:.3f}** ({skill['histogram_match']:.3f})"]


def translation_score_table(scores: list[tuple[str, dict | None]]) -> str:
    """Per GAN ``(key, metrics/gan_score/<key>.json or None)``: the translation score on paired renders, day →
    target (G_A) and target → day (G_B): MAE of doing nothing / the histogram-match baseline / the GAN, and
    ``mae_skill`` = 1 - MAE / MAE(identity) of the GAN (of the histogram match)."""
    header = ["GAN", "frames", "to target: MAE identity / hist. match / GAN", "skill GAN (hist. match)",
              "frames", "to day: MAE identity / hist. match / GAN", "skill GAN (hist. match)"]
    rows = []
    for key, doc in scores:
        if doc is None:
            rows.append([key, *([NOT_RUN] * (len(header) - 1))])
        elif not doc.get("available", False):
            rows.append([key, *([f"not scored: {doc.get('reason', 'no paired renders')}"] * (len(header) - 1))])
        else:
            rows.append([key, *_score_cells(doc["to_target"]), *_score_cells(doc["to_day"])])
    return markdown_table(header, rows)


def step_time_table(record: dict) -> str:
    """bench/results/train_step_time.json: one training step per input size, baseline vs GCPA (median time,
    images per second) and their ratio."""
    by_size: dict[tuple, dict] = {}
    for r in record["results"]:
        by_size.setdefault(tuple(r["size"]), {})[r["variant"]] = r
    rows = []
    for (w, h), variants in by_size.items():
        base, gcpa = variants["baseline"], variants["gcpa"]
        rows.append([f"{w}×{h}", str(record["batch"]),
                     f"{base['median_s']:.3f} s ({base['images_per_s']:.1f} img/s)",
                     f"{gcpa['median_s']:.3f} s ({gcpa['images_per_s']:.1f} img/s)",
                     f"{gcpa['ratio_to_baseline']:.3f}×"])
    return markdown_table(["input", "batch", "baseline", "GCPA", "ratio"], rows)


def gpu_table(record: dict) -> str:
    """bench/results/gpu_check.json: per variant, images/s, ms per step and peak memory, and the CPU/CUDA parity."""
    w, h = record["size"]
    rows = [[r["variant"], f"{w}×{h}", str(record["batch"]), f"{r['images_per_s']:.1f}", f"{r['step_ms']:.1f}",
             f"{r['peak_memory_gib']:.2f}"] for r in record["throughput"]]
    parity = record["parity"]
    return (markdown_table(["variant", "input", "batch", "images/s", "ms per step", "peak memory GiB"], rows)
            + f"\n\nMeasured on {record['device']} (torch {record['torch']}); CPU vs CUDA parity: disparity max abs "
            f"difference {parity['disp_max_abs_diff']:.2e}, loss difference {parity['loss_abs_diff']:.2e}.")
