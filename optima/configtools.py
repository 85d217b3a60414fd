"""Validation and loading machinery for the dataclass config model in optima/config.py.

`from_dict` builds a dataclass from plain data (YAML, CLI overrides), rejecting unknown keys and wrong types
with an error that names the key; `apply_overrides` merges `section.key=value` strings.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from typing import Any, Literal, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A config value or key is wrong; the message names it."""


@dataclasses.dataclass(frozen=True)
class Range:
    """Bounds of a numeric config value, or of every element of a tuple of them (lo exclusive if `open_lo`)."""

    lo: float
    hi: float
    open_lo: bool = False

    def holds(self, value: float) -> bool:
        return (value > self.lo if self.open_lo else value >= self.lo) and value <= self.hi

    def __str__(self) -> str:
        show = lambda v: str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"
        return f"{'(' if self.open_lo else '['}{show(self.lo)}, {show(self.hi)}]"


class In:
    """`In[int, 1, 4096]`: an annotation with inclusive bounds; `In[float, 0, 60, "open"]` excludes the lower
    one. Every int and float of the config model declares its bounds this way (tests/test_api.py checks that
    none is missing), so no value that sizes memory or cannot run gets past validation."""

    def __class_getitem__(cls, params):
        kind, lo, hi, *rest = params
        return typing.Annotated[kind, Range(lo, hi, open_lo=rest == ["open"])]


@functools.cache  # a class's annotations do not change; configs are built often (every replace, every env)
def bounds_of(cls) -> dict[str, Range]:
    """The declared Range of each field of a config dataclass that has one."""
    hints = typing.get_type_hints(cls, include_extras=True)
    return {name: next(m for m in hint.__metadata__ if isinstance(m, Range)) for name, hint in hints.items()
            if typing.get_origin(hint) is typing.Annotated and any(isinstance(m, Range) for m in hint.__metadata__)}


def _type_ok(value: Any, annotation: Any) -> bool:
    origin = typing.get_origin(annotation)
    if annotation is float:  # finite: NaN and inf would flow silently into observations and rewards
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is str:
        return isinstance(value, str)
    if origin is Literal:
        return value in typing.get_args(annotation)
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_type_ok(v, args[0]) for v in value)
        return len(value) == len(args) and all(_type_ok(v, a) for v, a in zip(value, args))
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, a) for a in typing.get_args(annotation))
    if annotation is type(None):
        return value is None
    if dataclasses.is_dataclass(annotation):
        return isinstance(value, annotation)
    return True


def _describe(annotation: Any) -> str:
    """An annotation as an error message names it: a Literal as its choices, a tuple of them by element."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is Literal:
        return " | ".join(map(str, args))
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis and typing.get_origin(args[0]) is Literal:
        return f"a list, each of {_describe(args[0])}"
    return str(annotation)


def check_types(instance: Any) -> None:
    """Every field's type, then its declared bounds (In[...])."""
    hints = typing.get_type_hints(type(instance))
    bounds = bounds_of(type(instance))
    for f in dataclasses.fields(instance):
        value = getattr(instance, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{type(instance).__name__}.{f.name} must be finite, got {value!r}")
        if not _type_ok(value, hints[f.name]):
            expected = _describe(hints[f.name])
            hint = " (YAML reads off/on/yes/no as booleans: quote the word)" if isinstance(value, bool) else ""
            raise ConfigError(f"{type(instance).__name__}.{f.name}: expected {expected}, got {value!r}{hint}")
        if f.name in bounds:
            values = value if isinstance(value, tuple) else (value,)
            if not all(bounds[f.name].holds(v) for v in values):
                raise ConfigError(f"{type(instance).__name__}.{f.name} must be in {bounds[f.name]}"
                                  f"{' (each element)' if isinstance(value, tuple) else ''}, got {value!r}")


def _coerce(value: Any, annotation: Any) -> Any:
    """Turn YAML/JSON shapes into the annotated ones (lists to tuples, ints to floats)."""
    origin = typing.get_origin(annotation)
    if isinstance(value, bool) and origin is Literal:  # YAML 1.1 reads a bare off/on as false/true
        word = "on" if value else "off"
        if word in typing.get_args(annotation):
            return word
    if annotation is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(annotation)
        inner = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
        if len(inner) != len(value):
            return tuple(value)
        return tuple(_coerce(v, a) for v, a in zip(value, inner))
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            coerced = _coerce(value, arg)
            if _type_ok(coerced, arg):
                return coerced
    return value


def from_dict(cls: type[T], data: dict[str, Any] | None, section: str = "") -> T:
    """Build dataclass `cls` from `data`, recursing into nested sections; unknown keys are errors."""
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    where = section or cls.__name__
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown} in '{where}' (known: {sorted(names)})")
    kwargs = {}
    for name, value in data.items():
        annotation = hints[name]
        if dataclasses.is_dataclass(annotation) and isinstance(value, dict):
            value = from_dict(annotation, value, section=f"{where}.{name}" if section else name)
        kwargs[name] = _coerce(value, annotation)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        if section and str(exc).startswith(f"{cls.__name__}."):  # name the key as the user writes it
            raise ConfigError(f"{section}.{str(exc)[len(cls.__name__) + 1:]}") from None
        raise
    except TypeError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def to_dict(instance: Any) -> dict[str, Any]:
    return {f.name: _plain(getattr(instance, f.name)) for f in dataclasses.fields(instance)}


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return to_dict(value)
    if isinstance(value, tuple):
        return list(value)
    return value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """`section.key=value` strings (YAML values) merged into nested plain data."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for item in overrides:
        key, sep, raw = item.partition("=")
        parts = key.split(".")
        if not sep or len(parts) != 2 or not all(parts):
            raise ConfigError(f"override {item!r} must look like section.key=value")
        section, name = parts
        out.setdefault(section, {})
        if not isinstance(out[section], dict):
            raise ConfigError(f"override {item!r}: {section!r} is not a section")
        out[section][name] = parse_value(raw)
    return out


def parse_value(raw: str) -> Any:
    """A YAML scalar or list; also '1e-3', which YAML 1.1 leaves a string."""
    import yaml

    value = yaml.safe_load(raw)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value
