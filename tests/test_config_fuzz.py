"""Bad params are refused at load time with one line naming the key.

Every number of every section carries a range in its type hint (checked below, so a new field without one
fails); a seeded fuzz draws a few hundred bad overrides of the repository's params.yaml from the schema
itself (wrong types, out-of-range numbers, NaN and infinity, reversed [low, high] pairs, unknown names,
empty lists and mappings, names of things that do not exist) and asserts a one-line ConfigError that
names the key; a subset goes through the CLI of every command that reads params.yaml (exit code 2, no
traceback), and the list of those commands is checked against the CLI's own (a new command is not left out).
"""

from __future__ import annotations

import dataclasses
import random
import subprocess
import sys
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import pytest
import yaml
from typer.testing import CliRunner

from pipeline.config import ConfigError, Params, load_params
from pipeline.config.model import DEEPEST_DECODER_CHANNELS
from pipeline.config.schema import NonEmpty, Ordered, Range
from stages.cli import app

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "params.yaml"


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls, include_extras=True)


def _unwrap(tp):
    """(base type, metadata list) of a possibly Annotated hint."""
    meta = []
    while typing.get_origin(tp) is Annotated:
        meta += list(tp.__metadata__)
        tp = typing.get_args(tp)[0]
    return tp, meta


def _unranged(tp, where: str, ranged: bool = False) -> list[str]:
    base, meta = _unwrap(tp)
    ranged = ranged or any(isinstance(m, Range) for m in meta)
    origin, args = typing.get_origin(base), typing.get_args(base)
    if dataclasses.is_dataclass(base):
        return [p for name, hint in _hints(base).items() for p in _unranged(hint, f"{base.__name__}.{name}")]
    if origin in (typing.Union, types.UnionType):
        return [p for a in args if a is not type(None) for p in _unranged(a, where, ranged)]
    if origin is tuple:
        return [p for a in args if a is not Ellipsis for p in _unranged(a, where, ranged)]
    if origin is dict:
        return _unranged(args[1], where, ranged)
    if origin is Literal or base in (bool, str) or base is Any:
        return []
    if base in (int, float):
        return [] if ranged else [where]
    raise AssertionError(f"{where}: unexpected schema type {base}")


def test_every_number_of_every_section_has_a_range():
    assert _unranged(Params, "Params") == []


def test_decoder_channels_match_the_model():
    from pipeline.models.depth_decoder import NUM_CH_DEC

    assert NUM_CH_DEC[-1] == DEEPEST_DECODER_CHANNELS


def test_the_repository_params_are_valid_and_in_range():
    load_params(PARAMS)


# ----------------------------------------------------------------------------------------------- the fuzz


def _leaves(tree: Any, prefix: str = ""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{prefix}{k}.")
    yield prefix.rstrip("."), tree


def _hint_of(path: str) -> Any:
    """The schema hint of a dotted params path (dict keys walk into the mapping's value type)."""
    tp: Any = Params
    for part in path.split("."):
        base, _ = _unwrap(tp)
        if typing.get_origin(base) in (typing.Union, types.UnionType):
            base = next(a for a in typing.get_args(base) if a is not type(None))
            base, _ = _unwrap(base)
        if dataclasses.is_dataclass(base):
            tp = _hints(base)[part]
        elif typing.get_origin(base) is dict:
            tp = typing.get_args(base)[1]
        else:
            raise KeyError(path)
    return tp


def _bad_values(tp) -> list[tuple[str, str]]:
    """(YAML text of a bad value, why) for one hint."""
    base, meta = _unwrap(tp)
    if typing.get_origin(base) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(base) if a is not type(None)]
        base, more = _unwrap(inner[0])
        meta += more
    origin = typing.get_origin(base)
    out = []
    ranges = [m for m in meta if isinstance(m, Range)]
    if base in (int, float):
        out += [("abc", "wrong type"), ("[1, 2]", "wrong type"), ("true", "a boolean for a number")]
        if base is int:
            out.append(("1.5", "a fraction for an integer"))
        else:
            out += [(".nan", "NaN"), (".inf", "infinity"), ("-.inf", "infinity")]
        for r in ranges:
            if r.low is not None:
                out.append((str(r.low if r.low_open else (r.low - 1 if base is int else r.low - 1e-3 - abs(r.low))),
                            "below the range"))
            if r.high is not None:
                out.append((str(r.high if r.high_open else r.high + 1 + abs(r.high)), "above the range"))
    elif base is bool:
        out += [("3", "a number for a boolean"), ("maybe", "a string for a boolean")]
    elif origin is Literal:
        out += [("nope_not_a_choice", "not one of the choices"), ("[1]", "a list for a choice")]
    elif origin is tuple:
        out += [("abc", "a string for a list"), ("{a: 1}", "a mapping for a list")]
        args = [a for a in typing.get_args(base) if a is not Ellipsis]
        if any(isinstance(m, NonEmpty) for m in meta) or Ellipsis in typing.get_args(base):
            out.append(("[]", "an empty list"))
        else:
            out.append(("[" + ", ".join(["1"] * (len(args) + 1)) + "]", "too many values"))
        if any(isinstance(m, Ordered) for m in meta):
            out.append(("[2.0, 1.0]" if not _has_range_excluding(args[0], 2.0) else None, "a reversed pair"))
        elem, elem_meta = _unwrap(args[0])
        elem_ranges = [m for m in elem_meta if isinstance(m, Range)]
        if elem in (int, float) and elem_ranges and elem_ranges[0].low is not None and len(args) >= 1:
            low = elem_ranges[0].low
            bad = low if elem_ranges[0].low_open else low - 1
            out.append(("[" + ", ".join([str(bad)] * (len(args) if Ellipsis not in typing.get_args(base) else 1))
                        + "]", "an element below its range"))
    elif origin is dict:
        out.append(("[1, 2]", "a list for a mapping"))
        if any(isinstance(m, NonEmpty) for m in meta):
            out.append(("{}", "an empty mapping"))
    elif base is str:
        if any(isinstance(m, NonEmpty) for m in meta):
            out.append(("''", "an empty string"))
        out.append(("[a, b]", "a list for a string"))
    elif dataclasses.is_dataclass(base):
        out += [("5", "a number for a section"), ("{not_a_field: 1}", "an unknown field")]
    return [(v, why) for v, why in out if v is not None]


def _has_range_excluding(tp, value: float) -> bool:
    _, meta = _unwrap(tp)
    return any(isinstance(m, Range) and not m.contains(value) for m in meta)


def bad_overrides(seed: int = 0, count: int = 300) -> list[tuple[str, str, str]]:
    """``count`` (override, key, why), drawn from every leaf and section of params.yaml, plus unknown names and
    names of profiles / settings that do not exist: one of every kind first, then a seeded sample."""
    data = yaml.safe_load(PARAMS.read_text())
    candidates = []
    for path, _ in _leaves(data):
        if not path:
            continue
        try:
            tp = _hint_of(path)
        except KeyError:
            continue
        for value, why in _bad_values(tp):
            candidates.append((f"{path}={value}", path, why))
        candidates.append((f"{path}_typo=1", path + "_typo", "an unknown name"))
    for key in ("synth.profile", "train.profile", "translation.profile", "extract.robotcar.setting"):
        candidates.append((f"{key}=no_such_entry", key, "a name that is not defined"))
    rng = random.Random(seed)
    rng.shuffle(candidates)
    first = {}
    for c in candidates:
        first.setdefault(c[2], c)
    rest = [c for c in candidates if c not in first.values()]
    return (list(first.values()) + rest)[:count]


def _named(message: str, key: str) -> bool:
    parts = [p for p in key.split(".") if p]
    return parts[-1] in message or ".".join(parts[:-1]) in message


BAD = bad_overrides()


def test_the_fuzz_draws_a_few_hundred_distinct_cases_of_every_kind():
    assert len(BAD) == 300 and len({o for o, _, _ in BAD}) == 300
    kinds = {why for _, _, why in BAD}
    for kind in ("below the range", "above the range", "NaN", "wrong type", "a reversed pair", "an unknown name",
                 "an empty list", "an empty mapping", "not one of the choices"):
        assert kind in kinds, kind


@pytest.mark.parametrize("chunk", range(6))
def test_bad_overrides_are_refused_with_one_line_naming_the_key(chunk):
    for override, key, why in BAD[chunk * 50:(chunk + 1) * 50]:
        with pytest.raises(ConfigError) as info:
            load_params(PARAMS, [override])
        message = str(info.value)
        assert "\n" not in message, (override, message)
        assert _named(message, key), (override, why, message)


# ----------------------------------------------------------------------------------------------- the CLI

#: every command that reads params.yaml, with the arguments it needs before it loads them
COMMANDS = (
    ["synth", "--out", "{tmp}/raw"],
    ["synth-check", "--root", "{tmp}/raw", "--out", "{tmp}/sc.json"],
    ["synth-paired", "--root", "{tmp}/raw", "--out", "{tmp}/pp"],
    ["extract", "robotcar", "--out", "{tmp}/rc"],
    ["extract", "nuscenes", "--out", "{tmp}/ns"],
    ["extract", "index", "robotcar", "--out", "{tmp}/rc.index.json"],
    ["extract", "index", "nuscenes", "--out", "{tmp}/ns.index.json"],
    ["gan", "train", "--dataset", "robotcar", "--target", "night", "--frames", "{tmp}/f", "--out", "{tmp}/g"],
    ["gan", "translate", "--dataset", "robotcar", "--target", "night", "--frames", "{tmp}/f",
     "--checkpoint", "{tmp}/g/generator.pt", "--out", "{tmp}/t"],
    ["gan", "translate-test", "--dataset", "robotcar", "--target", "night", "--frames", "{tmp}/f",
     "--checkpoint", "{tmp}/g/latest_net_G_B.pth", "--out", "{tmp}/tt"],
    ["gan", "translate-day-test", "--dataset", "robotcar", "--target", "night", "--frames", "{tmp}/f",
     "--checkpoint", "{tmp}/g/latest_net_G_A.pth", "--out", "{tmp}/dt"],
    ["gan", "score", "--model", "{tmp}/g", "--paired", "{tmp}/pp", "--dataset", "robotcar", "--target", "night",
     "--frames", "{tmp}/f"],
    ["pairs", "--dataset", "robotcar", "--frames", "{tmp}/f", "--translated", "{tmp}/t", "--out", "{tmp}/p"],
    ["summary"],
    ["pretrain", "--dataset", "robotcar", "--frames", "{tmp}/f", "--out", "{tmp}/pt", "--checkpoints", "{tmp}/pc"],
    ["train", "--dataset", "robotcar", "--frames", "{tmp}/f", "--pairs", "{tmp}/p", "--out", "{tmp}/m",
     "--checkpoints", "{tmp}/c"],
    ["evaluate", "--dataset", "robotcar", "--model", "{tmp}/m/model.pt", "--frames", "{tmp}/f", "--metrics",
     "{tmp}/e.json", "--report", "{tmp}/e.md", "--qualitative", "{tmp}/e.png", "--bins-csv", "{tmp}/e.csv"],
    ["report", "--exps", "--baseline", "b", "--show-json", "{tmp}/show.json", "--out", "{tmp}/x.md"],
    ["preview", "--lock", "{tmp}/dvc.lock"],
)
#: bad overrides sent through the CLI: three per command
CLI_CASES = 3 * len(COMMANDS)


def _command_path(args: list[str]) -> tuple[str, ...]:
    """The (sub)command an argument list names: its words before the first option."""
    words = []
    for a in args:
        if a.startswith("-"):
            break
        words.append(a)
    return tuple(words)


def _commands_reading_params(command, path: tuple[str, ...] = ()) -> set[tuple[str, ...]]:
    """Every leaf command of the CLI that takes --params."""
    subs = getattr(command, "commands", None)
    if subs:
        return {p for name, sub in subs.items() for p in _commands_reading_params(sub, (*path, name))}
    return {path} if any("--params" in getattr(p, "opts", ()) for p in command.params) else set()


def test_the_cli_cases_cover_every_command_that_reads_params():
    import typer.main

    reading = _commands_reading_params(typer.main.get_command(app))
    assert {("pretrain",), ("gan", "translate-test"), ("train",)} <= reading  # not vacuous
    assert sorted(reading - {_command_path(c) for c in COMMANDS}) == []


def test_every_command_refuses_bad_params_with_exit_code_2_and_no_traceback(tmp_path):
    runner = CliRunner()
    rng = random.Random(1)
    cases = rng.sample(BAD, CLI_CASES)
    for i, (override, key, why) in enumerate(cases):
        command = COMMANDS[i % len(COMMANDS)]
        args = [a.replace("{tmp}", str(tmp_path)) for a in command] + ["--params", str(PARAMS), "--set", override]
        result = runner.invoke(app, args)
        output = result.output  # stdout and stderr (Click 8.2 mixes them)
        assert result.exit_code == 2, (args, why, output, result.exception)
        assert "Traceback" not in output, (args, output)
        errors = [line for line in output.splitlines() if line.startswith("error:")]
        assert len(errors) == 1 and _named(errors[0], key), (args, output)
    assert not any(tmp_path.iterdir()), "a refused command wrote output"


def test_a_real_process_exits_2_with_one_line(tmp_path):
    out = subprocess.run([sys.executable, "-m", "stages", "train", "--dataset", "robotcar", "--frames",
                          str(tmp_path), "--pairs", str(tmp_path), "--out", str(tmp_path / "m"), "--checkpoints",
                          str(tmp_path / "c"), "--set", "model.heads=7"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == "error: params.yaml: model.heads: 7 must divide the prompt level's 256 channels " \
                                 "(1, 2, 4, 8, ...)"
