"""Options and error handling shared by every stage command."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from pipeline.config import ConfigError, Params, load_params

ParamsOption = Annotated[
    Path, typer.Option("--params", help="params.yaml to read (the single source of configuration).")
]
SetOption = Annotated[
    Optional[list[str]],
    typer.Option(
        "--set", help="Override a param, e.g. --set synth.seed=3 (same syntax as dvc exp run -S). " "Repeatable."
    ),
]


def load(params: Path, overrides: Optional[list[str]]) -> Params:
    """Load params or exit with a one-line error that names the key and the fix."""
    try:
        return load_params(params, overrides or ())
    except ConfigError as e:
        typer.secho(f"error: {e}", fg=typer.colors.RED, err=True)
        raise typer.Exit(2) from None


def fail(message: str) -> None:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(1)
