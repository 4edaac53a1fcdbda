"""`promptmono preview`: which stages `dvc exp run -S k=v ... [targets]` would re-run, and why (reads only)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Optional

import typer

from pipeline.config.loader import apply_override
from pipeline.utils.dvc_plan import (
    ALWAYS_CHANGED,
    CHANGED,
    DEPENDS_ON_ALWAYS_CHANGED,
    OUTPUTS_MISSING,
    UNCHANGED,
    UPSTREAM_CHANGED,
    PlanError,
    Verdict,
    plan,
    resolve_stages,
)
from stages.common import ParamsOption, fail, load

#: the order of the summary line
VERDICTS = (CHANGED, UPSTREAM_CHANGED, ALWAYS_CHANGED, DEPENDS_ON_ALWAYS_CHANGED, OUTPUTS_MISSING, UNCHANGED)


def read_yaml(path: Path) -> dict:
    """A YAML mapping read as DVC reads it (YAML 1.2: the lock's ``1e-05`` is a number), or exit naming the file."""
    from ruamel.yaml import YAML, YAMLError

    if not path.is_file():
        fail(f"{path}: not found")
    try:
        return YAML(typ="safe", pure=True).load(path.read_text()) or {}
    except YAMLError as e:
        fail(f"{path}: not valid YAML: {e}")


def overridden_params(params: Path, overrides: list[str]) -> dict:
    """params.yaml as a plain mapping with the overrides applied (they were checked against the schema first)."""
    data = read_yaml(params)
    for assignment in overrides:
        apply_override(data, assignment)
    return data


def table(verdicts: list[Verdict]) -> str:
    """Stage | verdict | reason, one line per reason, then a count per verdict."""
    width = max([len(v.stage) for v in verdicts] + [5])
    vwidth = max(len(v) for v in VERDICTS)
    lines = [f"{'stage':<{width}}  {'verdict':<{vwidth}}  reason", f"{'-' * width}  {'-' * vwidth}  {'-' * 6}"]
    for v in verdicts:
        reasons = v.reasons or ("",)
        lines.append(f"{v.stage:<{width}}  {v.verdict:<{vwidth}}  {reasons[0]}".rstrip())
        lines += [f"{'':<{width}}  {'':<{vwidth}}  {r}" for r in reasons[1:]]
    counts = [f"{sum(v.verdict == name for v in verdicts)} {name}" for name in VERDICTS]
    return "\n".join(lines + ["", ", ".join(counts)])


def preview(
    targets: Annotated[Optional[list[str]], typer.Argument(
        help="Stages (or foreach groups) to preview with their upstream, as dvc repro takes them; none: all.")] = None,
    set_: Annotated[Optional[list[str]], typer.Option(
        "--set", "-S", "--set-param", help="Override a param in memory, e.g. -S model.gcpa=false (as dvc exp run -S). "
        "Repeatable.")] = None,
    params: ParamsOption = Path("params.yaml"),
    dvc_yaml: Annotated[Path, typer.Option("--dvc-yaml", help="The pipeline file.")] = Path("dvc.yaml"),
    lock: Annotated[Path, typer.Option(help="The lock file (absent: every stage is new).")] = Path("dvc.lock"),
    as_json: Annotated[bool, typer.Option("--json", help="Print the verdicts as JSON.")] = False,
) -> None:
    """Which stages `dvc exp run -S key=value ... [TARGETS]` would re-run, and why, from dvc.yaml, dvc.lock, the
    params with the overrides and the md5 of the code deps; nothing is run or written. A changed stage re-runs and
    so does everything below it; an always-changed stage (the raw-data fingerprints) re-runs every time and the
    stages below it, with nothing of their own changed, re-run only if its output changes. A typo in an override
    is blamed as every stage blames it."""
    overrides = list(set_ or [])
    load(params, overrides)
    params_data = overridden_params(params, overrides)
    root = dvc_yaml.absolute().parent
    try:
        stages = resolve_stages(read_yaml(dvc_yaml), params_data)
        verdicts = plan(stages, read_yaml(lock) if lock.is_file() else {}, {"params.yaml": params_data}, root,
                        targets or [])
    except PlanError as e:
        fail(str(e))
    if as_json:
        typer.echo(json.dumps([{k: v for k, v in asdict(x).items() if k != "waits_on" or v} for x in verdicts],
                              indent=2))
    else:
        typer.echo(table(verdicts))
