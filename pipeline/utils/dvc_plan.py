"""Which stages of a DVC pipeline a ``dvc repro`` / ``dvc exp run`` would re-run, and why, read from
``dvc.yaml``, ``dvc.lock``, the params and the workspace files alone: nothing is run, nothing is written.

The rules are DVC's, for the forms of ``dvc.yaml`` this project uses:

- ``foreach`` over a list (``${item}``) or a mapping (``${key}``, ``${item}``, ``${item.field}``) expands into
  ``name@key`` stages; ``${a.b}`` elsewhere is looked up in the params (after the ``-S`` overrides, as DVC
  does); a string that is one ``${...}`` alone keeps the value's type.
- A stage is **changed** when it is not in the lock; its cmd differs; a declared param's value differs from the
  lock's; its deps or outs listed in ``dvc.yaml`` differ from the lock's; a dep that no stage produces differs in
  md5 from the lock's.
- A stage with nothing changed but an output the lock records missing from the workspace has **outputs missing**:
  ``dvc pull`` or the run cache restores them, else DVC re-runs it; the stages below it do not re-run for that
  (the same inputs give the same outputs, which DVC checks before running them).
- An **always changed** stage (``always_changed: true``) re-runs every time; whether its outputs change is
  unknown before it runs, so a stage below it, with nothing else changed, only *depends on* its output.
- A stage below a changed stage (one of its deps is, lies in or contains an output of it) re-runs with it.

A file's md5 is the md5 of its bytes (DVC 3 ``hash: md5``). A directory's is DVC's tree hash: the md5 of the
JSON list ``[{"md5": <file md5>, "relpath": <posix path>}, ...]`` sorted by relpath (``json.dumps`` with sorted
keys) plus ``.dir``, over the files that ``.dvcignore`` does not exclude. When it differs, the lock's listing is
read from the cache (``.dvc/cache/files/md5/xx/yyy.dir``) to name the files that changed, if it is there.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import pathspec

#: the params file a bare param name refers to
DEFAULT_PARAMS_FILE = "params.yaml"
#: one ``${name}`` reference (DVC's interpolation syntax)
REFERENCE = re.compile(r"\$\{\s*([^}\s]+)\s*\}")

CHANGED = "changed"
ALWAYS_CHANGED = "always changed"
UPSTREAM_CHANGED = "upstream changed"
DEPENDS_ON_ALWAYS_CHANGED = "depends on always-changed output"
OUTPUTS_MISSING = "outputs missing"
UNCHANGED = "unchanged"


class PlanError(ValueError):
    """dvc.yaml cannot be resolved, or a target names no stage."""


@dataclass(frozen=True)
class StageSpec:
    """One resolved stage of dvc.yaml: ``params`` are (file, dotted key) pairs; ``outs`` include metrics and plots."""

    name: str
    cmd: str
    deps: tuple[str, ...]
    outs: tuple[str, ...]
    params: tuple[tuple[str, str], ...]
    always_changed: bool


@dataclass(frozen=True)
class Verdict:
    """What would happen to one stage, and the reasons (own changes first, then the upstream stages)."""

    stage: str
    verdict: str
    reasons: tuple[str, ...]
    waits_on: tuple[str, ...] = ()  # the always-changed stages above it whose outputs decide it


# ----------------------------------------------------------------------------------------------- resolving


def lookup(data, dotted: str):
    """The value at ``a.b.c`` of nested mappings; KeyError naming the missing part."""
    node = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(dotted)
        node = node[part]
    return node


def interpolate(value, context: dict):
    """``value`` with every ``${name}`` replaced from ``context`` (recursively through lists and mappings)."""
    if isinstance(value, dict):
        return {interpolate(k, context): interpolate(v, context) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, context) for v in value]
    if not isinstance(value, str):
        return value
    whole = REFERENCE.fullmatch(value)
    if whole:
        return _reference(whole.group(1), context)
    return REFERENCE.sub(lambda m: _as_text(m.group(1), _reference(m.group(1), context)), value)


def _reference(name: str, context: dict):
    try:
        return lookup(context, name)
    except KeyError:
        raise PlanError(f"dvc.yaml: ${{{name}}} names nothing in the params or the foreach item") from None


def _as_text(name: str, value) -> str:
    if isinstance(value, (dict, list)):
        raise PlanError(f"dvc.yaml: ${{{name}}} is a {type(value).__name__}, not a value to embed in a string")
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def expand_foreach(name: str, body: dict, params: dict) -> dict[str, dict]:
    """The ``name@key`` stage bodies of a ``foreach``/``do`` stage (a list's items are their own keys)."""
    items = interpolate(body["foreach"], params)
    pairs = items.items() if isinstance(items, dict) else ((str(item), item) for item in items)
    return {f"{name}@{key}": interpolate(body["do"], {**params, "item": item, "key": key}) for key, item in pairs}


def _paths(entries) -> tuple[str, ...]:
    """Paths of a deps/outs/metrics/plots list (an entry is a path or a one-key mapping path -> options)."""
    return tuple(normalise(next(iter(e)) if isinstance(e, dict) else e) for e in entries or ())


def _params(entries) -> tuple[tuple[str, str], ...]:
    out = []
    for e in entries or ():
        if isinstance(e, dict):
            out += [(file, key) for file, keys in e.items() for key in keys or ()]
        else:
            out.append((DEFAULT_PARAMS_FILE, e))
    return tuple(out)


def stage_spec(name: str, body: dict) -> StageSpec:
    """A resolved stage body as a :class:`StageSpec`."""
    outs = sum((_paths(body.get(kind)) for kind in ("outs", "metrics", "plots")), ())
    return StageSpec(name=name, cmd=str(body.get("cmd", "")), deps=_paths(body.get("deps")), outs=outs,
                     params=_params(body.get("params")), always_changed=bool(body.get("always_changed", False)))


def resolve_stages(dvc_yaml: dict, params: dict) -> dict[str, StageSpec]:
    """Every stage of a parsed dvc.yaml, foreach groups expanded, ``${...}`` resolved against ``params``."""
    stages = {}
    for name, body in (dvc_yaml.get("stages") or {}).items():
        bodies = expand_foreach(name, body, params) if "foreach" in body else {name: interpolate(body, params)}
        stages.update({n: stage_spec(n, b) for n, b in bodies.items()})
    return stages


def normalise(path: str) -> str:
    """A dvc.yaml path as DVC compares them: posix, no ``./`` prefix, no trailing slash."""
    return os.path.normpath(str(path)).replace(os.sep, "/")


# ----------------------------------------------------------------------------------------------- the graph


def _overlaps(dep: str, out: str) -> bool:
    return dep == out or dep.startswith(out + "/") or out.startswith(dep + "/")


def producers(stages: dict[str, StageSpec]) -> dict[str, tuple[str, ...]]:
    """Stage -> the stages whose outputs its deps are, lie in or contain (its direct upstream)."""
    return {
        name: tuple(other for other, o in stages.items() if other != name
                    and any(_overlaps(d, out) for d in s.deps for out in o.outs))
        for name, s in stages.items()
    }


def produced(dep: str, stages: dict[str, StageSpec]) -> bool:
    """Whether some stage writes ``dep`` (or part of it): then its content is that stage's business."""
    return any(_overlaps(dep, out) for s in stages.values() for out in s.outs)


def upstream_closure(targets: list[str], upstream: dict[str, tuple[str, ...]]) -> set[str]:
    """The targets and every stage above them."""
    seen, todo = set(), list(targets)
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo += upstream[name]
    return seen


def select_targets(targets: list[str], stages: dict[str, StageSpec]) -> list[str]:
    """Stage names of ``targets``: a stage name, or a foreach group's name for all its ``@`` stages."""
    names = []
    for target in targets:
        group = [n for n in stages if n.split("@", 1)[0] == target]
        if target in stages:
            names.append(target)
        elif group:
            names += group
        else:
            close = difflib.get_close_matches(target, list(stages) + sorted({n.split("@")[0] for n in stages}), 1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise PlanError(f"target '{target}' names no stage of dvc.yaml{hint}")
    return names


def topological(names: set[str], upstream: dict[str, tuple[str, ...]], order: list[str]) -> list[str]:
    """``names`` ordered upstream first (ties in dvc.yaml order)."""
    done: list[str] = []

    def visit(name: str) -> None:
        if name in done or name not in names:
            return
        for up in upstream[name]:
            visit(up)
        done.append(name)

    for name in order:
        if name in names:
            visit(name)
    return done


# ----------------------------------------------------------------------------------------------- hashing


def file_md5(path: Path) -> str:
    """md5 of a file's bytes."""
    digest = hashlib.md5()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def ignore_spec(root: Path) -> pathspec.PathSpec:
    """The patterns of ``root/.dvcignore`` (gitignore syntax), empty without one."""
    file = root / ".dvcignore"
    return pathspec.PathSpec.from_lines("gitignore", file.read_text().splitlines() if file.is_file() else [])


def tree_listing(directory: Path, root: Path, ignore: pathspec.PathSpec) -> dict[str, str]:
    """relpath -> md5 of every file of ``directory`` that ``.dvcignore`` keeps (paths relative to ``root``)."""
    listing = {}
    for base, dirs, files in os.walk(directory):
        rel_base = Path(base).relative_to(root).as_posix()
        dirs[:] = [d for d in dirs if not ignore.match_file(f"{rel_base}/{d}/")]
        for f in files:
            if not ignore.match_file(f"{rel_base}/{f}"):
                listing[Path(base, f).relative_to(directory).as_posix()] = file_md5(Path(base, f))
    return listing


def tree_md5(listing: dict[str, str]) -> str:
    """DVC's directory hash of a relpath -> md5 listing."""
    entries = [{"md5": md5, "relpath": rel} for rel, md5 in sorted(listing.items())]
    return hashlib.md5(json.dumps(entries, sort_keys=True).encode("utf-8")).hexdigest() + ".dir"


def cached_listing(root: Path, dir_md5: str) -> dict[str, str] | None:
    """The lock's listing of a directory from the local cache, None when it is not there."""
    manifest = root / ".dvc" / "cache" / "files" / "md5" / dir_md5[:2] / dir_md5[2:]
    if not manifest.is_file():
        return None
    return {e["relpath"]: e.get("md5") for e in json.loads(manifest.read_text())}


# ----------------------------------------------------------------------------------------------- changes


def dep_change(path: str, locked: dict, root: Path, ignore: pathspec.PathSpec) -> str | None:
    """Why a dep that no stage produces differs from its lock entry (None when it does not)."""
    where, want = root / path, str(locked.get("md5", ""))
    if not where.exists():
        return f"dep {path} is missing"
    if where.is_file():
        return None if file_md5(where) == want else f"dep {path} changed (md5)"
    if not where.resolve().is_relative_to(root.resolve()):
        return f"dep {path}: cannot tell, a directory outside the repository is not hashed"
    listing = tree_listing(where, root, ignore)
    if tree_md5(listing) == want:
        return None
    old = cached_listing(root, want)
    if old is None:
        return f"dep {path} changed (directory hash; its old listing is not in the cache, so the files are not named)"
    names = sorted(k for k in set(old) | set(listing) if old.get(k) != listing.get(k))
    shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
    return f"dep {path} changed: {shown}"


def leaf_differences(key: str, old, new) -> list[str]:
    """``key.sub: old -> new`` for every leaf where two param values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        return sum((leaf_differences(f"{key}.{k}", old.get(k), new.get(k)) for k in sorted(set(old) | set(new),
                                                                                           key=str)), [])
    return [] if old == new else [f"{key}: {json.dumps(old)} -> {json.dumps(new)}"]


def param_changes(spec: StageSpec, locked: dict, params_files: dict[str, dict]) -> list[str]:
    """Params whose value (after the overrides) differs from the lock's."""
    reasons = []
    for file, key in spec.params:
        try:
            value = lookup(params_files.get(file, {}), key)
        except KeyError:
            reasons.append(f"param {key} is not in {file}")
            continue
        recorded = (locked.get("params") or {}).get(file, {})
        if key not in recorded:
            reasons.append(f"param {key} is new (not in the lock)")
        else:
            reasons += [f"param {d}" for d in leaf_differences(key, recorded[key], value)]
    return reasons


def declared_changes(spec: StageSpec, locked: dict) -> list[str]:
    """cmd, deps and outs of dvc.yaml against the lock's."""
    reasons = [] if " ".join(str(locked.get("cmd", "")).split()) == " ".join(spec.cmd.split()) else ["cmd changed"]
    for kind, declared in (("deps", spec.deps), ("outs", spec.outs)):
        recorded = {normalise(e["path"]) for e in locked.get(kind) or ()}
        reasons += [f"{kind[:-1]} {p} is new (not in the lock)" for p in declared if p not in recorded]
        reasons += [f"{kind[:-1]} {p} was dropped" for p in sorted(recorded - set(declared))]
    return reasons


def missing_outputs(locked: dict | None, root: Path) -> list[str]:
    """Outputs the lock records that the workspace lacks."""
    return [normalise(e["path"]) for e in (locked or {}).get("outs") or () if not (root / e["path"]).exists()]


def own_changes(spec: StageSpec, locked: dict | None, stages: dict[str, StageSpec], params_files: dict[str, dict],
                root: Path, ignore: pathspec.PathSpec) -> list[str]:
    """Every reason of the stage itself to re-run (empty: it is up to date as far as its own inputs go)."""
    if locked is None:
        return ["never run (not in dvc.lock)"]
    reasons = declared_changes(spec, locked) + param_changes(spec, locked, params_files)
    for entry in locked.get("deps") or ():
        path = normalise(entry["path"])
        if path in spec.deps and not produced(path, stages):
            reasons += [r for r in [dep_change(path, entry, root, ignore)] if r]
    return reasons


# ----------------------------------------------------------------------------------------------- the plan


def plan(stages: dict[str, StageSpec], lock: dict, params_files: dict[str, dict], root: Path,
         targets: list[str] = ()) -> list[Verdict]:
    """The verdict of every stage of ``targets`` and their upstream (all stages without targets), upstream first.

    ``lock`` is the parsed dvc.lock; ``params_files`` maps a params file name to its parsed content with the
    overrides applied; ``root`` is the repository the paths are relative to."""
    upstream = producers(stages)
    chosen = upstream_closure(select_targets(list(targets), stages), upstream) if targets else set(stages)
    root = root.resolve()
    locked, ignore = (lock or {}).get("stages") or {}, ignore_spec(root)
    verdicts: dict[str, Verdict] = {}
    for name in topological(chosen, upstream, list(stages)):
        own = own_changes(stages[name], locked.get(name), stages, params_files, root, ignore)
        missing = missing_outputs(locked.get(name), root)
        verdicts[name] = combine(stages[name], own, missing, [verdicts[u] for u in upstream[name]])
    return list(verdicts.values())


def combine(spec: StageSpec, own: list[str], missing: list[str], above: list[Verdict]) -> Verdict:
    """One stage's verdict from its own changes, its missing outputs and its direct upstream's verdicts."""
    reruns = [v.stage for v in above if v.verdict in (CHANGED, UPSTREAM_CHANGED)]
    waits = tuple(sorted({s for v in above for s in v.waits_on}))
    upstream_reasons = [f"upstream {s} would re-run" for s in reruns]
    if missing:
        upstream_reasons.append(f"outputs missing from the workspace: {', '.join(missing)}")
    if waits:
        upstream_reasons.append(f"depends on the output of {', '.join(waits)} (always changed)")
    if spec.always_changed and not own:
        return Verdict(spec.name, ALWAYS_CHANGED, ("re-runs every time (always_changed); its outputs decide the "
                                                  "stages below it", *upstream_reasons), (spec.name,))
    if own:
        extra = ["also re-runs every time (always_changed)"] if spec.always_changed else []
        return Verdict(spec.name, CHANGED, tuple(own + extra + upstream_reasons))
    if reruns:
        return Verdict(spec.name, UPSTREAM_CHANGED, tuple(upstream_reasons), waits)
    if missing:
        return Verdict(spec.name, OUTPUTS_MISSING, tuple(upstream_reasons + ["dvc pull or the run cache restores "
                                                                             "them, else DVC re-runs the stage"]),
                       waits)
    if waits:
        return Verdict(spec.name, DEPENDS_ON_ALWAYS_CHANGED,
                       (f"nothing of its own changed; re-runs only if the output of {', '.join(waits)} changes",),
                       waits)
    return Verdict(spec.name, UNCHANGED, ())

