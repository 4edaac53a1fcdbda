"""`promptmono report --exps`: one comparison table of all DVC experiments (ablations)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import fail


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
    atomic_write_text(out, text)
    typer.echo(text)
