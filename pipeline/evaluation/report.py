"""Human-readable outputs of an evaluation: the markdown tables, the qualitative figure and the CSVs.

The markdown has two parts. "This run": per condition (with its test-set size from the metrics' counts)
the model's rows and the trivial baselines' in paper Table 1's columns (RobotCar) or Table 2's (nuScenes),
then the counts, pose and prompt tables. "Paper, real data": the paper's published rows
(:mod:`pipeline.evaluation.paper`) in tables of their own, so that a figure of this run is never read as a
row of the paper's table. The header links the qualitative picture and the abs_rel-by-distance CSV. Every
file is written atomically (``pipeline.utils.atomic``).

A translated condition (``eval.translated_day_test``: ``night_translated``, ...) gets its own block and rows,
titled "Night (day test frames translated by the GAN, day GT)" (:func:`condition_title`), after its rendered one; the
per-image CSV gives it in its ``condition`` column with the day frame's id and cluster.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np
import pandas as pd

from pipeline.evaluation.clusters import cluster_plural
from pipeline.evaluation.evaluate import EvaluationResult, QualitativeSample, cap_key
from pipeline.evaluation.metrics import METRIC_NAMES
from pipeline.evaluation.paper import (
    ABLATION_METRICS,
    TABLE1,
    TABLE2,
    TABLE2_CONDITIONS,
    TABLE2_METRICS,
    TABLE3,
    TABLE4,
)
from pipeline.evaluation.protocols import get_protocol
from pipeline.evaluation.testset import is_translated, rendered_key
from pipeline.utils.atomic import atomic_write_bytes, atomic_write_text

PAPER_LABEL = {"robotcar": "paper (real RobotCar)", "nuscenes": "paper (real nuScenes)"}
DATASET_TITLE = {"robotcar": "Oxford RobotCar", "nuscenes": "nuScenes"}
#: Table 1 block titles of our condition keys
BLOCK_TITLE = {"day": "Day", "night": "Night", "day-clear": "Day-clear", "day-rain": "Day-rain"}
#: the title of a translated condition (testset.translated_key): its rendered condition's title, then this
TRANSLATED_TITLE = "{} (day test frames translated by the GAN, day GT)"
BASELINE_TITLE = {"flat": "flat depth (median-scaled)", "mean_depth": "mean GT depth (median-scaled)"}
COLUMN_TITLE = {"abs_rel": "abs_rel ↓", "sq_rel": "sq_rel ↓", "rmse": "rmse ↓", "rmse_log": "rmse_log ↓",
                "a1": "δ<1.25 ↑", "a2": "δ<1.25² ↑", "a3": "δ<1.25³ ↑"}
#: the paper's frame notation of a network input size (Table 1 caption)
FRAMES_NOTATION = {(512, 256): "M", (576, 320): "M*"}
#: train.data -> the paper's train-data notation (T(.) = translated)
DATA_NOTATION = {"robotcar": {"translated": "dT(n)", "day": "d", "night": "n"},
                 "nuscenes": {"translated": "dT(nr)", "day": "d", "night": "n"}}
DECIMALS = 3
BINS_COLUMNS = ("condition", "bin_low", "bin_high", "bin_centre", "abs_rel", "pixels")

# qualitative figure
COLOUR_MAP = "magma"  # near = bright, as Monodepth2's disparity figures
DISPARITY_PERCENTILE = 95  # colour scale top: this percentile of the GT disparity (Monodepth2 style)
GT_DILATE_FRACTION = 0.006  # GT points are dilated to this fraction of the image width (odd kernel)
NO_GT_GREY = 0.5  # pixels without GT (distinct from every magma colour)
FIGURE_WIDTH_IN = 15.0
FIGURE_DPI = 100
TITLE_HEIGHT_IN = 0.3


# --------------------------------------------------------------------------------------------------
# Labels
# --------------------------------------------------------------------------------------------------


def train_data_label(meta: dict, dataset: str) -> tuple[str, str]:
    """``(frames, data)`` in the paper's notation (e.g. ``("M", "dT(n)")``) of a model's meta. The data label
    is that of the dataset the model was trained on (``meta["dataset"]``; ``dataset``, the evaluated one, when
    the meta does not say): a RobotCar model scored on nuScenes was trained on ``dT(n)``, not ``dT(nr)``."""
    size = tuple(meta.get("size") or ())
    frames = FRAMES_NOTATION.get(size, "x".join(str(v) for v in size) or "?")
    if (meta.get("velocity_weight") or 0) > 0:
        frames += "v"
    trained_on = meta.get("dataset") or dataset
    data = DATA_NOTATION.get(trained_on, {}).get(meta.get("train_data"), meta.get("train_data") or "–")
    return frames, data


def condition_title(condition: str) -> str:
    """The title of a metrics key: ``Night``; a translated condition says what its frames are."""
    if is_translated(condition):
        rendered = rendered_key(condition)
        return TRANSLATED_TITLE.format(BLOCK_TITLE.get(rendered, rendered))
    return BLOCK_TITLE.get(condition, condition)


def method_label(meta: dict) -> str:
    if meta.get("kind") == "monodepth2":
        return "Monodepth2 weights"
    prompt = meta.get("prompt_module")
    return {"gcpa": "PromptMono (GCPA)", "pgm_pim": "PromptMono (PGM+PIM)"}.get(prompt, "PromptMono baseline")


def baseline_title(name: str, block: dict, dataset: str) -> str:
    """Row label of a baseline; the mean-depth one says what it averages (its ``estimate``)."""
    estimate = block.get("estimate")
    if name != "mean_depth" or not estimate:
        return BASELINE_TITLE[name]
    return f"mean GT depth of other {cluster_plural(dataset)}, {estimate['cell_px']}-px cells (median-scaled)"


def _baseline_notes(result: EvaluationResult) -> list[str]:
    estimate = (result.baselines.get("mean_depth") or {}).get("estimate")
    if not estimate:
        return []
    per_condition = ", ".join(f"{condition_title(c)} {n}" for c, n in estimate["clusters"].items())
    alone = [condition_title(c) for c, n in estimate["clusters"].items() if n < 2]
    return [f"- mean-depth baseline: each pixel gets the mean GT depth of its {estimate['cell_px']}x"
            f"{estimate['cell_px']}-px cell over the test images of the OTHER clusters of the same condition (a "
            "cell without their GT: the smallest coarser cell with some); a cluster is a "
            f"{estimate['cluster_unit']}; clusters per condition: {per_condition}."
            + (f" {', '.join(alone)}: one cluster, no other one to average, so the baseline is not scored there "
               "(–)." if alone else "")]


def _fmt(value: Optional[float]) -> str:
    return "–" if value is None else f"{value:.{DECIMALS}f}"


def _fmt_ci(block: dict, condition: str, key: str, metric: str) -> str:
    """A mean metric of ``block[condition][key]`` with its bootstrap interval beside it, when the block has one."""
    value = _fmt(block[condition][key][metric])
    ci = ((block[condition].get("ci") or {}).get(key) or {}).get(metric)
    return value if not ci else f"{value} [{ci[0]:.{DECIMALS}f}, {ci[1]:.{DECIMALS}f}]"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


# --------------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------------


def _test_frames(result: EvaluationResult, condition: str) -> int:
    return int(result.metrics[condition]["counts"]["frames"])


def _condition_heading(result: EvaluationResult, condition: str) -> str:
    """``Night: 20 test frames`` (the condition's own count, from the metrics)."""
    n = _test_frames(result, condition)
    return f"{condition_title(condition)}: {n} test frame{'' if n == 1 else 's'}"


def _this_run_rows(result: EvaluationResult, condition: str, meta: dict, dataset: str,
                   metrics: Sequence[str]) -> list[list[str]]:
    """Per cap: the model's row and the trivial baselines' rows of one condition."""
    frames, data = train_data_label(meta, dataset)
    rows = []
    for cap in result.caps:
        key = cap_key(cap)
        rows.append([f"**{method_label(meta)}**", f"{frames} {data}", meta.get("backbone", "?"), key,
                     *(_fmt_ci(result.metrics, condition, key, m) for m in metrics)])
        rows += [[baseline_title(name, block, dataset), "–", "–", key, *(_fmt_ci(block, condition, key, m)
                                                                       for m in metrics)]
                 for name, block in result.baselines.items()]
    return rows


def _robotcar_this_run(result: EvaluationResult, meta: dict) -> list[str]:
    header = ["Method", "Train data", "Backbone", "Max depth", *(COLUMN_TITLE[m] for m in METRIC_NAMES)]
    lines: list[str] = []
    for condition in result.conditions:
        rows = _this_run_rows(result, condition, meta, "robotcar", METRIC_NAMES)
        lines += [f"### {_condition_heading(result, condition)}", "", *_table(header, rows), ""]
    return lines


def _robotcar_paper() -> list[str]:
    """Paper Table 1 per condition (every published cap) and Tables 3-4 (the ablations' cap)."""
    header = ["Method", "Train data", "Backbone", "Max depth", *(COLUMN_TITLE[m] for m in METRIC_NAMES)]
    lines: list[str] = []
    for condition in dict.fromkeys(r.condition for r in TABLE1):
        rows = [[r.method, f"{r.frames} {r.data}", r.backbone, cap_key(r.cap_m),
                 *(_fmt(r.values[m]) for m in METRIC_NAMES)]
                for r in sorted((r for r in TABLE1 if r.condition == condition), key=lambda r: r.cap_m)]
        lines += [f"### Table 1, {condition_title(condition)}", "", *_table(header, rows), ""]
    ablation_header = ["Method", *(COLUMN_TITLE[m] for m in ABLATION_METRICS)]
    for condition in dict.fromkeys(r.condition for r in TABLE3):
        rows = [[f"{title}: {r.method}", *(_fmt(r.values[m]) for m in ABLATION_METRICS)]
                for title, table in (("Table 3", TABLE3), ("Table 4", TABLE4)) for r in table
                if r.condition == condition]
        lines += [f"### Tables 3-4 ({cap_key(TABLE3[0].cap_m)}, M, ResNet18), {condition_title(condition)}",
                  "", *_table(ablation_header, rows), ""]
    return lines


def _nuscenes_this_run(result: EvaluationResult, meta: dict) -> list[str]:
    conditions = [c for c in TABLE2_CONDITIONS if c in result.conditions]
    header = ["Method", "Train data", "Max depth", *(f"{BLOCK_TITLE[c]} {COLUMN_TITLE[m]}" for c in conditions
                                                     for m in TABLE2_METRICS)]
    frames, data = train_data_label(meta, "nuscenes")
    rows = []
    for cap in result.caps:
        key = cap_key(cap)
        rows.append([f"**{method_label(meta)}**", f"{frames} {data}", key,
                     *(_fmt_ci(result.metrics, c, key, m) for c in conditions for m in TABLE2_METRICS)])
        rows += [[baseline_title(n, b, "nuscenes"), "–", key,
                  *(_fmt_ci(b, c, key, m) for c in conditions for m in TABLE2_METRICS)]
                 for n, b in result.baselines.items()]
    sizes = ", ".join(f"{condition_title(c)} {_test_frames(result, c)}" for c in result.conditions)
    lines = [f"### Table 2 layout (test frames: {sizes})", "", *_table(header, rows), ""]
    full_header = ["Condition", "Method", "Max depth", *(COLUMN_TITLE[m] for m in METRIC_NAMES)]
    full = []
    for c in result.conditions:
        for cap in result.caps:
            key = cap_key(cap)
            full.append([condition_title(c), f"**{method_label(meta)}**", key,
                         *(_fmt_ci(result.metrics, c, key, m) for m in METRIC_NAMES)])
            full += [[condition_title(c), baseline_title(n, b, "nuscenes"), key,
                      *(_fmt_ci(b, c, key, m) for m in METRIC_NAMES)] for n, b in result.baselines.items()]
    return lines + ["### All seven metrics", "", *_table(full_header, full), ""]


def _nuscenes_paper() -> list[str]:
    """Paper Table 2 (its rows at the 80 m cap)."""
    header = ["Method", "Train data", *(f"{BLOCK_TITLE[c]} {COLUMN_TITLE[m]}" for c in TABLE2_CONDITIONS
                                        for m in TABLE2_METRICS)]
    rows = [[r.method, f"{r.frames} {r.data}", *(_fmt(r.values[f"{c}/{m}"]) for c in TABLE2_CONDITIONS
                                                for m in TABLE2_METRICS)] for r in TABLE2]
    return [f"### Table 2 ({cap_key(TABLE2[0].cap_m)})", "", *_table(header, rows), ""]


def _counts_table(result: EvaluationResult) -> list[str]:
    header = ["Condition", "Frames with GT", "Targets without GT", "Max depth", "Images scored", "Pixels",
              "Ratio median", "Ratio std (ratio / median)"]
    rows = []
    for c in result.conditions:
        counts = result.metrics[c]["counts"]
        for cap in result.caps:
            k = counts[cap_key(cap)]
            rows.append([condition_title(c), str(counts["frames"]), str(counts["no_gt"]), cap_key(cap),
                         str(k["images"]), str(k["pixels"]), _fmt(k["ratio_median"]), _fmt(k["ratio_std"])])
    return ["### Counts", "", *_table(header, rows), ""]


def _pose_ci(row: dict, key: str) -> str:
    ci = (row.get("ci") or {}).get(key)
    return _fmt(row.get(key)) if not ci else f"{_fmt(row.get(key))} [{ci[0]:.{DECIMALS}f}, {ci[1]:.{DECIMALS}f}]"


def _pose_table(result: EvaluationResult) -> list[str]:
    """The learned pose net against the dataset poses on the test chains (absent for GT-pose models)."""
    if not result.pose:
        return []
    header = ["Condition", "Pairs", "Mean step (m)", "t error (model units)", "t error (% of step)",
              "|t| pred / true", "Alignment scale", "Aligned t error (% of step)", "Step-length correlation",
              "t direction cosine",
              "R error (deg)", "ATE mean ± std", "ATE snippet frames"]
    rows = []
    for c, r in result.pose.items():
        ate = "–" if r["ate_mean"] is None else f"{r['ate_mean']:.4f} ± {r['ate_std']:.4f}"
        rows.append([condition_title(c), str(r["pairs"]), _fmt(r["step_m"]), _fmt(r["translation_error_m"]),
                     _pose_ci(r, "translation_error_pct"), _fmt(r["translation_ratio"]), _fmt(r.get("alignment_scale")),
                     _pose_ci(r, "aligned_translation_error_pct"), _fmt(r.get("step_correlation")),
                     _fmt(r["translation_cosine"]),
                     _fmt(r["rotation_error_deg"]), ate, str(r["ate_snippet_frames"] or "–")])
    return ["### Pose (learned pose net vs the dataset poses, consecutive test frames)", "",
            "Raw errors compare the model's units with metres: read them for a metric model (velocity or GT "
            "scale). Aligned: the translations times one least-squares scale per condition (the figures for a "
            "median-scaled model). ATE: Monodepth2's evaluate_pose.py protocol (snippets scale-aligned to the "
            "reference).", "",
            *_table(header, rows), ""]


def _sig(value: Optional[float]) -> str:
    """Four significant digits (the prompt figures span 1e-4 to 1e1), "–" for None."""
    return "–" if value is None else f"{value:.4g}"


def _prompt_tables(result: EvaluationResult) -> list[str]:
    """GCPA's prompt selection per condition and the day-vs-other mix distances (absent without GCPA)."""
    prompt = result.prompt
    if not prompt:
        return []
    scale = prompt["scale"]
    lines = ["### Prompt selection (GCPA, over the test images)", "",
             f"Each image mixes the {prompt['prompts']} prompts with softmax weights per head ({prompt['heads']} "
             f"heads); the learnable scale s (the paper's 1/tau) is {_sig(scale['mean'])} (heads "
             f"{_sig(scale['min'])} to {_sig(scale['max'])}), so the logit range is at most 2s. Entropy at its "
             "maximum and a top weight near 1/N: every image gets the uniform mix. Std columns: across the "
             "condition's images; path: what the prompts add to the feature (Conv1x1 of the mixed values); "
             "feature: what it is added to. A path std well below the feature std: the prompts add a near-constant "
             "bias.", "", *_prompt_condition_table(prompt), ""]
    if prompt["mix_distance"]:
        reference = condition_title(prompt["reference"])
        lines += [f"Mix distance: total variation between the mean mixes of {reference} and each condition (per "
                  f"head, averaged; 0 = the same mix), its {100 * result.intervals.get('confidence', 0.95):g} % "
                  f"bootstrap interval over {prompt['resampled']}, and the chance level: that quantile of the "
                  "distance when the pooled clusters are shuffled between the two conditions (p: the share of "
                  "shuffles that reach the observed distance; few clusters cannot give a small p). A distance "
                  "within the chance level is no evidence that the prompt mix depends on the condition.", "",
                  *_prompt_distance_table(prompt), ""]
    return lines


def _prompt_condition_table(prompt: dict) -> list[str]:
    header = ["Condition", "Images", f"Entropy (max {_sig(prompt['entropy_max'])})",
              f"Top weight (uniform {_sig(1 / prompt['prompts'])})", "Logit range", "Weights std", "Mean mix",
              "Path mean abs", "Path std", "Feature mean abs", "Feature std", "Path std / path mean abs",
              "Path std / feature std"]
    rows = [[condition_title(c), str(b["images"]), _sig(b["entropy"]), _sig(b["top_weight"]),
             _sig(b["logit_range"]), _sig(b.get("weights_std")), " ".join(_fmt(v) for v in b["mean_weights"]),
             _sig(b["path_abs"]), _sig(b.get("path_std")), _sig(b["feature_abs"]), _sig(b.get("feature_std")),
             _sig(b.get("path_std_to_path_abs")), _sig(b.get("path_std_to_feature_std"))]
            for c, b in prompt["conditions"].items()]
    return _table(header, rows)


def _prompt_distance_table(prompt: dict) -> list[str]:
    reference = condition_title(prompt["reference"])
    header = ["Condition", f"Mix distance to {reference} [interval]", "Chance level", "p", "Smallest possible p",
              "Clusters (reference / this)"]
    rows = [[condition_title(c), f"{_sig(d['total_variation'])} [{_sig(d['ci'][0])}, {_sig(d['ci'][1])}]",
             _sig(d["null_high"]), _sig(d["p_value"]), _sig(d.get("p_min")),
             f"{d['clusters'][0]} / {d['clusters'][1]}"]
            for c, d in prompt["mix_distance"].items()]
    return _table(header, rows)


def _links(links: Optional[dict]) -> list[str]:
    """The header line that links the report's picture and CSV (paths relative to the report)."""
    if not links:
        return []
    return [f"- pictures and plots: [input | prediction | ground truth]({links['qualitative']}) (qualitative rows "
            f"per condition); [abs_rel by distance]({links['bins']}) (CSV of the largest cap; a DVC plot: "
            "`dvc plots show`)"]


def render_markdown(result: EvaluationResult, dataset: str, model_meta: dict, data_label: str,
                    links: Optional[dict] = None) -> str:
    """The report: header, "This run" (this run's tables), "Paper, real data" (the published tables).
    ``links``: ``{"qualitative": path, "bins": path}`` relative to the report, or None."""
    protocol = get_protocol(result.protocol)
    ours_label = f"ours (this run, {data_label})"
    frames, data = train_data_label(model_meta, dataset)
    sizes = ", ".join(f"{condition_title(c)} {_test_frames(result, c)}" for c in result.conditions)
    lines = [
        f"# Depth evaluation: {DATASET_TITLE.get(dataset, dataset)}", "",
        f"- model: {method_label(model_meta)} ({model_meta.get('kind')}, {model_meta.get('path')}), "
        f"{model_meta.get('backbone')}, input {'x'.join(map(str, model_meta.get('size', [])))}, "
        f"train data {frames} {data}, steps {model_meta.get('steps')}, pose {model_meta.get('pose_source')}, "
        f"profile {model_meta.get('profile')}",
        f"- protocol: `{result.protocol}` ({protocol.source}); scaling: {result.scaling}; caps: "
        f"{', '.join(cap_key(c) for c in result.caps)}",
        f"- test frames per condition: {sizes} ({data_label})",
        *_links(links),
        f"- **{ours_label}**: the tables under \"This run\", computed here. **{PAPER_LABEL[dataset]}**: the tables "
        "under \"Paper, real data\", the PromptMono paper's published numbers, measured on the real dataset. "
        "Compare the two only when this run's frames are the real test set under the same protocol and setting.",
        "- baselines are always median-scaled (they carry no scale); the model uses the scaling above.",
        *_baseline_notes(result),
        *([f"- `[low, high]` beside a value computed here: its {100 * result.intervals['confidence']:g} % "
           f"percentile-bootstrap interval over the test images ({result.intervals['resamples']} resamples, "
           "seeded); consecutive frames of one drive are correlated, so it is optimistic on few stretches."]
          if result.intervals else []), "",
    ]
    lines += [f"> note: {n}" for n in result.notes] + ([""] if result.notes else [])
    lines += ["## This run", ""]
    lines += _robotcar_this_run(result, model_meta) if dataset == "robotcar" else \
        _nuscenes_this_run(result, model_meta)
    lines += _counts_table(result)
    lines += _pose_table(result)
    lines += _prompt_tables(result)
    title = DATASET_TITLE.get(dataset, dataset)
    lines += [f"## Paper, real data ({title})", "",
              f"The published numbers of the PromptMono paper, measured on the real {title} test sets; not computed "
              "here.", ""]
    lines += _robotcar_paper() if dataset == "robotcar" else _nuscenes_paper()
    return "\n".join(lines).rstrip() + "\n"


# --------------------------------------------------------------------------------------------------
# Figure
# --------------------------------------------------------------------------------------------------


def _colourise(disparity: np.ndarray, vmin: float, vmax: float, mask: Optional[np.ndarray] = None) -> np.ndarray:
    from matplotlib import colormaps

    span = max(vmax - vmin, np.finfo(np.float32).eps)
    rgb = colormaps[COLOUR_MAP](np.clip((disparity - vmin) / span, 0.0, 1.0))[..., :3]
    if mask is not None:
        rgb[~mask] = NO_GT_GREY
    return rgb


def colour_range(disparity: np.ndarray) -> tuple[float, float]:
    """Colour scale ``(vmin, vmax)`` of a row: the farthest disparity to its DISPARITY_PERCENTILE-th percentile
    (of the GT, so prediction and GT share the reference's scale; Monodepth2 uses the 95th percentile)."""
    return float(disparity.min()), float(np.percentile(disparity, DISPARITY_PERCENTILE))


def _dilated_gt_disparity(gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Disparity of the sparse GT dilated for visibility (max filter: the nearest point wins) and its mask."""
    disparity = np.where(gt > 0, 1.0 / np.maximum(gt, np.finfo(np.float32).tiny), 0.0).astype(np.float32)
    k = max(1, int(GT_DILATE_FRACTION * gt.shape[1])) | 1
    dilated = cv2.dilate(disparity, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    return dilated, dilated > 0


def render_figure(samples: Sequence[QualitativeSample]) -> bytes:
    """PNG bytes: one row per sample: input | predicted depth | GT (dilated), one colour scale per row."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not samples:
        fig = Figure(figsize=(FIGURE_WIDTH_IN / 3, 1), dpi=FIGURE_DPI)
        fig.text(0.5, 0.5, "no qualitative samples (eval.qualitative_per_condition = 0)", ha="center", va="center")
    else:
        aspect = samples[0].gt.shape[0] / samples[0].gt.shape[1]
        row_h = FIGURE_WIDTH_IN / 3 * aspect + TITLE_HEIGHT_IN
        fig = Figure(figsize=(FIGURE_WIDTH_IN, row_h * len(samples)), dpi=FIGURE_DPI)
        axes = fig.subplots(len(samples), 3, squeeze=False)
        for row, s in zip(axes, samples):
            pred_disp = 1.0 / s.pred
            gt_disp, gt_mask = _dilated_gt_disparity(s.gt)
            vmin, vmax = colour_range(1.0 / s.gt[s.gt > 0] if (s.gt > 0).any() else pred_disp.ravel())
            h, w = s.gt.shape
            image = cv2.resize(s.image, (w, h), interpolation=cv2.INTER_LINEAR)
            panels = (image, _colourise(pred_disp, vmin, vmax), _colourise(gt_disp, vmin, vmax, gt_mask))
            titles = (f"{s.condition} {s.frame_id}: input", "prediction (magma on 1/depth: near = bright)",
                      "GT (LiDAR points, dilated; same scale)")
            for ax, panel, title in zip(row, panels, titles):
                ax.imshow(panel)
                ax.set_title(title, fontsize=9)
                ax.axis("off")
        fig.tight_layout()
    buf = io.BytesIO()
    FigureCanvasAgg(fig).print_png(buf)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------------
# CSV and files
# --------------------------------------------------------------------------------------------------


def bins_table(result: EvaluationResult) -> pd.DataFrame:
    """Per-distance abs_rel of the model at the largest cap; bins without GT pixels are left out."""
    rows = [{**r, "bin_centre": (r["bin_low"] + r["bin_high"]) / 2} for r in result.bins if r["pixels"] > 0]
    return pd.DataFrame(rows, columns=list(BINS_COLUMNS))


def per_image_table(result: EvaluationResult) -> pd.DataFrame:
    columns = ["frame_id", "condition", "cap_m", *METRIC_NAMES, "ratio", "valid_pixels", "cluster"]
    return pd.DataFrame(result.per_image, columns=columns)


def write_report(result: EvaluationResult, dataset: str, model_meta: dict, out_md: str | Path, out_png: str | Path,
                 out_csv: str | Path, data_label: Optional[str] = None) -> None:
    """Write the markdown report (linking the PNG and the CSV), the qualitative PNG and the per-distance CSV
    (each atomically)."""
    label = data_label or f"{dataset} test frames"
    links = {name: Path(os.path.relpath(Path(path).absolute(), Path(out_md).absolute().parent)).as_posix()
             for name, path in (("qualitative", out_png), ("bins", out_csv))}
    atomic_write_text(out_md, render_markdown(result, dataset, model_meta, label, links))
    atomic_write_bytes(out_png, render_figure(result.samples))
    atomic_write_text(out_csv, bins_table(result).to_csv(index=False, float_format="%.6g"))


def write_per_image(result: EvaluationResult, path: str | Path) -> None:
    atomic_write_text(path, per_image_table(result).to_csv(index=False, float_format="%.6g"))
