"""`promptmono report --exps`: one comparison table of all DVC experiments (ablations)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import ParamsOption, SetOption, fail, load

#: where `evaluate` (dvc.yaml) writes each dataset's per-image metrics, in every experiment's commit
PER_IMAGE_DEFAULT = "reports/{dataset}_per_image.csv"
#: the frames an experiment was evaluated on, in the workspace (only read for per-image CSVs without clusters)
FRAMES_DEFAULT = "data/interim/{dataset}"


def report(
    exps: Annotated[bool, typer.Option("--exps", help="Compare the DVC experiments (`dvc exp show --json`).")] = False,
    out: Annotated[Path, typer.Option(help="Markdown file to write.")] = Path("reports/experiments.md"),
    all_commits: Annotated[
        bool, typer.Option("--all-commits", "-A", help="Include experiments of every commit (dvc exp show -A).")
    ] = False,
    only: Annotated[
        Optional[list[str]], typer.Option("--only", help="Keep only these experiment names (repeatable).")
    ] = None,
    dataset: Annotated[
        Optional[list[str]], typer.Option("--dataset", help="Only these datasets' metrics (repeatable).")
    ] = None,
    show_json: Annotated[
        Optional[Path], typer.Option(help="Read a saved `dvc exp show --json` output instead of running dvc.")
    ] = None,
    baseline: Annotated[
        Optional[str],
        typer.Option(help="Also compare every other configuration with this experiment's, image by image: the "
                     "difference of abs_rel and a1 per condition and cap with the verdict of "
                     "pipeline/evaluation/verdict.py (a t interval over seeds x clusters of test images at "
                     "eval.confidence; runs named NAME-s<seed> are the seeds of NAME, paired by train.seed). Where the "
                     "compared runs are single seeds, every label says that training noise is not in the interval."),
    ] = None,
    per_image: Annotated[
        str, typer.Option(help="Per-image metrics CSV of each experiment's commit ({dataset} is replaced).")
    ] = PER_IMAGE_DEFAULT,
    frames: Annotated[
        str, typer.Option(help="Frames folder ({dataset} is replaced) whose frames.parquet labels the clusters of "
                          "per-image CSVs written before evaluate added their `cluster` column.")
    ] = FRAMES_DEFAULT,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Write one table with a row per experiment: the ablation switches (train.data, model.gcpa,
    model.prompt, model.cgpb, loss.sd_weight, ...) and abs_rel / a1 per dataset, condition and cap,
    followed by the workspace's trivial baselines (flat and mean depth, median-scaled); with --baseline NAME,
    the paired differences of every other configuration from NAME's and their verdicts (better / worse / cannot be
    decided). Queue the paper's ablations with `experiments/ablations.sh`, run them, then call this."""
    import json

    from pipeline.evaluation.experiments import comparison_markdown, dvc_exp_show, experiment_rows
    from pipeline.utils.atomic import atomic_write_text

    if not exps:
        fail("nothing to report: pass --exps")
    cfg = load(params, set_).eval  # a bad param stops the command before dvc runs
    try:
        show = json.loads(show_json.read_text()) if show_json else dvc_exp_show(["-A"] if all_commits else [])
    except (OSError, ValueError, RuntimeError) as e:
        fail(str(e))
    rows = experiment_rows(show)
    if only:
        rows = [r for r in rows if r["name"] in only]
    if dataset:
        keep = {f"metrics/{d}.json" for d in dataset}
        for r in rows:
            r["metrics"] = {k: v for k, v in r["metrics"].items() if k in keep or not k.startswith("metrics/")}
    if not rows:
        fail("no experiments found (run `dvc exp run` or experiments/ablations.sh first)")
    text = "# Experiments\n\nFrom `dvc exp show --json`; metrics are this repository's synthetic-world figures " \
           "unless the params point at real data.\n\n" + comparison_markdown(rows)
    if baseline:
        text += "\n## Paired comparisons\n\n" + _paired_section(rows, baseline, per_image, frames, cfg, dataset)
    atomic_write_text(out, text)
    typer.echo(text)


def _paired_section(rows: list[dict], baseline: str, per_image: str, frames: str, cfg,
                    datasets: Optional[list[str]]) -> str:
    """Per dataset: every configuration's per-image tables against the baseline configuration's, runs paired by
    seed (pipeline/evaluation/paired.py)."""
    from pipeline.evaluation.experiments import configuration_of, seed_groups

    if baseline not in {r["name"] for r in rows}:
        fail(f"--baseline {baseline!r} is not among the experiments: {sorted(r['name'] for r in rows)}")
    try:
        groups = seed_groups(rows)
    except ValueError as e:
        fail(str(e))
    base_name = configuration_of(baseline)
    names = datasets or sorted({p.split("/")[-1][:-5] for r in rows for p in r["metrics"]
                                if p.startswith("metrics/") and p.count("/") == 1 and p.endswith(".json")})
    return "\n".join(_paired_dataset(ds, groups, base_name, per_image.format(dataset=ds),
                                      frames.format(dataset=ds), cfg) for ds in names)


def _seeded_tables(runs: list[dict], path: str, clusters) -> tuple[object, list[str]]:
    """The per-image table of a configuration's runs (a ``seed`` column: each run's train.seed) with clusters, and
    the runs that have no such file."""
    from pipeline.evaluation.claims import UNKNOWN_SEED
    from pipeline.evaluation.experiments import SEED_PARAM, dotted_get, per_image_table, seeded_table, with_clusters

    tables, absent = {}, []
    for run in runs:
        table = per_image_table(run["rev"], path)
        if table is None:
            absent.append(run["name"])
            continue
        seed = dotted_get(run["params"], SEED_PARAM)
        labels = None if "cluster" in table.columns else clusters()
        tables[UNKNOWN_SEED if seed is None else seed] = with_clusters(table, labels, f"{path} of {run['name']}")
    return (seeded_table(tables) if tables else None), absent


def _paired_dataset(ds: str, groups: dict[str, list[dict]], base_name: str, path: str, frames_dir: str, cfg) -> str:
    from functools import cache
    from pathlib import Path

    from pipeline.evaluation.clusters import read_frame_clusters
    from pipeline.evaluation.paired import compare, paired_markdown

    @cache
    def clusters():  # only for per-image CSVs without a cluster column
        if not (Path(frames_dir) / "frames.parquet").is_file():
            return None
        return read_frame_clusters(frames_dir, cfg.cluster_stretch_m, cfg.cluster_fallback_frames)

    try:
        reference, _ = _seeded_tables(groups[base_name], path, clusters)
    except ValueError as e:
        fail(f"{base_name}, {path}: {e}")
    if reference is None:
        return f"### {ds}\n\n`{path}` is missing in every run of `{base_name}`: nothing to pair.\n"
    paired, skipped = [], []
    for name, runs in groups.items():
        if name == base_name:
            continue
        try:
            table, absent = _seeded_tables(runs, path, clusters)
            skipped += absent
            if table is not None:
                paired += compare(name, table, reference, cfg.confidence, baseline_name=base_name)
        except ValueError as e:
            fail(f"{name} vs {base_name}, {path}: {e}")
    text = paired_markdown(ds, base_name, paired, cfg.confidence)
    if skipped:
        text += f"\nNo `{path}` in: {', '.join(skipped)}.\n"
    return text
