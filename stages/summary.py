"""`promptmono summary`: parameter counts of the configured depth and pose networks."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from stages.common import ParamsOption, SetOption, load


def summary(params: ParamsOption = Path("params.yaml"), set_: SetOption = None) -> None:
    """Print (JSON) the parameter counts of the networks that `model` and `pose` in params.yaml describe:
    encoder (with and without the unused ImageNet fc), baseline decoder, prompt module (GCPA or PGM+PIM)
    with a per-part breakdown, depth net, pose net and the trained total. The nets are built with random
    weights; nothing is read or written. Try `--set model.cgpb=false` or `--set model.prompt=pgm_pim`."""
    from pipeline.models.summary import parameter_summary

    cfg = load(params, set_)
    typer.echo(json.dumps(parameter_summary(cfg.model, cfg.pose), indent=2))
