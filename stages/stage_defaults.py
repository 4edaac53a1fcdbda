"""The options a command leaves out, taken from its own dvc.yaml stage when run in the repository root.

`promptmono train --dataset robotcar` in the repository root runs what `dvc repro train@robotcar` runs: each
path option left out is the one the `cmd` of the dvc.yaml stage `train@robotcar` passes (`${item}` replaced
by the dataset), so dvc.yaml stays the one place where the pipeline's paths are written. Outside the
repository root (no dvc.yaml in the working directory) the required options must be given, and the error
names those missing.
"""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Mapping, Optional, Sequence

import yaml

#: the pipeline definition, read from the working directory (the repository root)
DVC_YAML = Path("dvc.yaml")


class StageDefaultsError(ValueError):
    """A stage of dvc.yaml that cannot give the options (no such stage, a cmd DVC alone can resolve)."""


def stage_cmd(dvc_yaml: Mapping, stage: str, item: str) -> str:
    """The ``cmd`` of the foreach stage ``stage@item`` of parsed dvc.yaml ``dvc_yaml``, ``${item}`` replaced."""
    definition = (dvc_yaml.get("stages") or {}).get(stage)
    if not isinstance(definition, dict) or "foreach" not in definition:
        raise StageDefaultsError(f"dvc.yaml: no foreach stage {stage!r}")
    items = definition["foreach"]
    if not isinstance(items, list) or item not in items:
        raise StageDefaultsError(f"dvc.yaml: no stage {stage}@{item} (the stage {stage!r} runs for {items})")
    cmd = str((definition.get("do") or {}).get("cmd") or "").replace("${item}", item)
    if "${" in cmd:
        raise StageDefaultsError(f"dvc.yaml: the cmd of {stage}@{item} has a variable only DVC resolves: {cmd}")
    return cmd


def cmd_options(cmd: str) -> dict[str, str]:
    """``{"--option": "value"}`` of a command line (flags without a value, e.g. ``--preview``, are left out)."""
    words = shlex.split(cmd)
    return {w: v for w, v in zip(words, words[1:]) if w.startswith("--") and not v.startswith("--")}


def stage_options(stage: str, item: str, dvc_yaml: Path = DVC_YAML) -> dict[str, str]:
    """The options dvc.yaml's stage ``stage@item`` passes to its command; ``{}`` without a ``dvc_yaml``."""
    if not dvc_yaml.is_file():
        return {}
    try:
        parsed = yaml.safe_load(dvc_yaml.read_text()) or {}
    except yaml.YAMLError as e:
        raise StageDefaultsError(f"{dvc_yaml}: not valid YAML: {e}") from None
    return cmd_options(stage_cmd(parsed, stage, item))


def with_stage_defaults(stage: str, item: str, given: Mapping[str, Optional[Path]], required: Sequence[str],
                        dvc_yaml: Path = DVC_YAML) -> dict[str, Optional[Path]]:
    """``given`` (option -> value, None: left out) with each value left out taken from the stage ``stage@item`` of
    ``dvc_yaml`` when its cmd passes that option; a ``required`` option still missing raises StageDefaultsError
    naming all of them."""
    if all(given[o] is not None for o in given):
        return dict(given)
    defaults = stage_options(stage, item, dvc_yaml)
    filled = {o: v if v is not None else (Path(defaults[o]) if o in defaults else None) for o, v in given.items()}
    missing = [o for o in required if filled[o] is None]
    if missing:
        where = (f"the stage {stage}@{item} of {dvc_yaml} does not pass them" if dvc_yaml.is_file()
                 else f"no {dvc_yaml} here to take them from: run in the repository root or give them")
        raise StageDefaultsError(f"missing option(s) {', '.join(missing)} ({where})")
    return filled
