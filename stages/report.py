"""`promptmono report --exps`: one comparison table of all DVC experiments (ablations)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import ParamsOption, SetOption, fail, load

#: where `evaluate` (dvc.yaml) writes each dataset's per-image metrics, in every experiment's commit
PER_IMAGE_DEFAULT = "reports/{dataset}_per_image.csv"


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
        typer.Option(help="Also compare every other experiment with this one, image by image: the paired-"
                     "bootstrap difference of abs_rel and a1 per condition and cap, marked where its interval "
                     "excludes 0 (eval.confidence, eval.bootstrap_resamples, eval.bootstrap_seed)."),
    ] = None,
    per_image: Annotated[
        str, typer.Option(help="Per-image metrics CSV of each experiment's commit ({dataset} is replaced).")
    ] = PER_IMAGE_DEFAULT,
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Write one table with a row per experiment: the ablation switches (train.data, model.gcpa,
    model.prompt, model.cgpb, loss.sd_weight, ...) and abs_rel / a1 per dataset, condition and cap,
    followed by the workspace's trivial baselines (flat and mean depth, median-scaled).
    Queue the paper's ablations with `experiments/ablations.sh`, run them, then call this."""
    import json

    from pipeline.evaluation.experiments import comparison_markdown, dvc_exp_show, experiment_rows
    from pipeline.utils.atomic import atomic_write_text

    if not exps:
        fail("nothing to report: pass --exps")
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
        text += "\n## Paired comparisons\n\n" + _paired_section(rows, baseline, per_image, load(params, set_).eval,
                                                               dataset)
    atomic_write_text(out, text)
    typer.echo(text)


def _paired_section(rows: list[dict], baseline: str, per_image: str, cfg, datasets: Optional[list[str]]) -> str:
    """Per dataset: every experiment's per-image table against the baseline's (pipeline/evaluation/paired.py)."""
    from pipeline.evaluation.experiments import per_image_table
    from pipeline.evaluation.paired import compare, paired_markdown
    from pipeline.utils.hashing import stable_seed

    base = next((r for r in rows if r["name"] == baseline), None)
    if base is None:
        fail(f"--baseline {baseline!r} is not among the experiments: {sorted(r['name'] for r in rows)}")
    names = datasets or sorted({p.split("/")[-1][:-5] for r in rows for p in r["metrics"]
                                if p.startswith("metrics/") and p.count("/") == 1 and p.endswith(".json")})
    parts = []
    for ds in names:
        path = per_image.format(dataset=ds)
        reference = per_image_table(base["rev"], path)
        if reference is None:
            parts.append(f"### {ds}\n\n`{path}` is missing in `{baseline}` ({base['rev']}): nothing to pair.\n")
            continue
        paired, skipped = [], []
        for row in rows:
            if row["name"] == baseline:
                continue
            table = per_image_table(row["rev"], path)
            if table is None:
                skipped.append(row["name"])
                continue
            try:
                paired += compare(row["name"], table, reference, cfg.confidence, cfg.bootstrap_resamples,
                                  stable_seed(cfg.bootstrap_seed, "paired", ds))
            except ValueError as e:
                fail(f"{row['name']} vs {baseline}, {path}: {e}")
        text = paired_markdown(ds, baseline, paired, cfg.confidence)
        if skipped:
            text += f"\nNo `{path}` in: {', '.join(skipped)}.\n"
        parts.append(text)
    return "\n".join(parts)
