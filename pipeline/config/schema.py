"""The schema machinery of the config package: :class:`ConfigError` and building frozen dataclasses.

:func:`build` turns plain data into a dataclass, checking every field against its type hint (unknown keys
and wrong types raise :class:`ConfigError` naming the key and what is allowed). Numbers carry their
allowed range in the hint (``Annotated[float, Range(0, 1)]``, or the aliases below: :data:`Positive`,
:data:`Probability`, ...), checked at load time whatever the command; NaN and infinity are refused
everywhere. ``Ordered`` marks a ``[low, high]`` pair, ``NonEmpty`` a list or mapping that needs an entry.
Cross-field rules (a profile name that must exist, ``min_depth < max_depth``) live in each section's
``__post_init__``. ``tests/test_config_fuzz.py`` checks that every number of every section has a range.
The section modules (``synth.py``, ``extract.py``, ...) import this module only; ``params.py`` assembles
them and ``loader.py`` reads ``params.yaml``, so imports inside the package run one way: schema <- sections
<- params <- loader.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Annotated, Any, Literal


class ConfigError(ValueError):
    """A params file or override that does not match the schema."""


@dataclasses.dataclass(frozen=True)
class Range:
    """The allowed interval of a number (or of every number of a list): ``low``/``high`` (None: unbounded),
    each end closed unless ``*_open``."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def contains(self, v: float) -> bool:
        if self.low is not None and (v <= self.low if self.low_open else v < self.low):
            return False
        return not (self.high is not None and (v >= self.high if self.high_open else v > self.high))

    def describe(self) -> str:
        if self.low is not None and self.high is not None:
            return f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            return f"{'<' if self.high_open else '<='} {self.high:g}"
        return "finite"

    def check(self, value: Any, key: str) -> None:
        for i, v in _numbers(value, key):
            if not math.isfinite(v) or not self.contains(v):
                raise ConfigError(f"{i}: {v!r} is out of range; allowed: {self.describe()}")


@dataclasses.dataclass(frozen=True)
class Ordered:
    """A ``[low, high]`` pair (of a uniform draw, a jitter range): ``low <= high`` (``<`` when strict)."""

    strict: bool = False

    def check(self, value: Any, key: str) -> None:
        low, high = value
        if low > high or (self.strict and low == high):
            op = "<" if self.strict else "<="
            raise ConfigError(f"{key}: [{low}, {high}] is reversed; give [low, high] with low {op} high")


@dataclasses.dataclass(frozen=True)
class NonEmpty:
    """A list, mapping or string that needs at least one entry."""

    def check(self, value: Any, key: str) -> None:
        if len(value) == 0:
            raise ConfigError(f"{key}: empty; give at least one entry")


def _numbers(value: Any, key: str):
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            yield from _numbers(v, f"{key}[{i}]")
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from _numbers(v, f"{key}.{k}")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield key, value


#: common ranges
Positive = Annotated[float, Range(0, low_open=True)]
NonNegative = Annotated[float, Range(0)]
Probability = Annotated[float, Range(0, 1)]
PositiveInt = Annotated[int, Range(1)]
NonNegativeInt = Annotated[int, Range(0)]
Seed = Annotated[int, Range(0, 2**32 - 1)]  # numpy and torch seeds
Workers = Annotated[int, Range(0, 64)]  # processes (0: in the calling process)
FilePath = Annotated[str, NonEmpty()]  # a file or folder (relative to the repository root)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is Annotated:
        converted = _convert(value, args[0], key)
        if converted is not None:
            for check in tp.__metadata__:
                check.check(converted, key)
        return converted
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping for {tp.__name__}, got {type(value).__name__}")
        return build(tp, value, key)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{key}: invalid value {value!r}")
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"{key}: {value!r} is not one of {list(args)}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {value!r}")
        return {str(k): _convert(v, args[1], f"{key}.{k}") for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{key}: {value!r} is not a finite number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise ConfigError(f"{key}: unsupported schema type {_type_name(tp)}")


def build(cls: type, data: dict, prefix: str = "") -> Any:
    """Build dataclass ``cls`` from ``data``; unknown keys and wrong types raise ConfigError."""
    hints = typing.get_type_hints(cls, include_extras=True)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        keys = ", ".join(f"{k!r}{f' (did you mean {m!r}?)' if (m := closest(k, names)) else ''}" for k in unknown)
        raise ConfigError(f"{prefix or 'params'}: unknown key(s) {keys}; allowed: {names}")
    kwargs = {}
    for name in names:
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], f"{prefix}.{name}" if prefix else name)
    required = [f.name for f in dataclasses.fields(cls) if f.name not in kwargs
                and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if required:
        raise ConfigError(f"{prefix or 'params'}: missing key(s) {required}")
    try:
        return cls(**kwargs)
    except ConfigError as e:  # a cross-field rule of __post_init__: say where it sits
        if prefix and not str(e).startswith(prefix):
            raise ConfigError(f"{prefix}: {e}") from None
        raise


def closest(key: str, allowed: typing.Sequence[str]) -> str | None:
    """The allowed name most like ``key`` (a typo's intended name: difflib's ratio >= 0.6), None when none is."""
    matches = difflib.get_close_matches(str(key), list(allowed), n=1)
    return matches[0] if matches else None


def _unwrapped(tp: Any) -> Any:
    """``tp`` without ``Annotated`` and without ``None`` of an optional (a union of several types: as it is)."""
    while True:
        if typing.get_origin(tp) is Annotated:
            tp = typing.get_args(tp)[0]
        elif typing.get_origin(tp) in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp
            tp = args[0]
        else:
            return tp


def check_key(cls: type, key: str) -> None:
    """Raise ConfigError when the dotted ``key`` (an override's, ``model.gcpa``) names no field of dataclass ``cls``:
    "unknown key 'gcpaa' in model; did you mean 'gcpa'?". A mapping field (``train.profiles``) takes any key;
    below a field that is neither a dataclass nor a mapping the key is left to :func:`build`'s checks."""
    tp, parts = cls, key.split(".")
    for i, part in enumerate(parts):
        tp = _unwrapped(tp)
        if dataclasses.is_dataclass(tp):
            names = [f.name for f in dataclasses.fields(tp)]
            if part not in names:
                where = ".".join(parts[:i]) or "params"
                match = closest(part, names)
                raise ConfigError(f"unknown key {part!r} in {where}; "
                                  + (f"did you mean {match!r}?" if match else f"allowed: {names}"))
            tp = typing.get_type_hints(tp, include_extras=True)[part]
        elif typing.get_origin(tp) is dict:
            tp = typing.get_args(tp)[1]
        else:
            return


def to_dict(obj: Any) -> Any:
    """Plain-data view of a config object (for checkpoints and manifest metadata)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj
