"""Reading ``params.yaml`` into the typed, frozen :class:`pipeline.config.params.Params`.

``params.yaml`` is the single source of truth. :func:`load_params` reads it, applies ``--set`` overrides
(the ``dvc exp run -S key=value`` syntax) and builds the frozen dataclasses; an unknown key or a value of
the wrong type raises :class:`ConfigError` naming the key and what is allowed.
"""

from __future__ import annotations

import typing
from pathlib import Path

import yaml

from pipeline.config.params import Params
from pipeline.config.schema import ConfigError, build, check_key


def apply_override(data: dict, assignment: str) -> None:
    """Apply one ``a.b.c=value`` override in place (value parsed as YAML, like ``dvc exp run -S``)."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected key=value")
    key, raw = assignment.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"--set {assignment!r}: empty key")
    value = yaml.safe_load(raw) if raw.strip() else ""
    node = data
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(f"--set {key}: {'.'.join(parts[: i + 1])} is not a section")
        node = nxt
    node[parts[-1]] = value


def check_override_key(assignment: str) -> None:
    """Blame an override whose key names no param: "--set model.gcpaa=false: unknown key 'gcpaa' in model; did you
    mean 'gcpa'?" (the malformed ones are left to :func:`apply_override`)."""
    key = assignment.split("=", 1)[0].strip()
    if "=" in assignment and key:
        try:
            check_key(Params, key)
        except ConfigError as e:
            raise ConfigError(f"--set {assignment}: {e}") from None


def load_params(path: str | Path = "params.yaml", overrides: typing.Sequence[str] = ()):
    """Read ``path``, apply overrides and return the typed :class:`pipeline.config.params.Params`."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: params file not found (pass --params PATH)")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    for assignment in overrides:
        check_override_key(assignment)
        apply_override(data, assignment)
    try:
        return build(Params, data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
