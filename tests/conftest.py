"""Shared fixtures: one real `tiny` synthetic tree per test session (generated through the CLI)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"


@pytest.fixture(scope="session")
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="session")
def tiny_tree(tmp_path_factory) -> Path:
    """`promptmono synth --profile tiny --preview` into a temporary directory."""
    from stages.cli import app

    out = tmp_path_factory.mktemp("synth") / "tiny"
    result = CliRunner().invoke(
        app, ["synth", "--out", str(out), "--profile", "tiny", "--preview", "--params", str(PARAMS)]
    )
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="session")
def tiny_summary(tiny_tree) -> dict:
    return json.loads((tiny_tree / "synthetic_summary.json").read_text())
