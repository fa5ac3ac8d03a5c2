"""Tables to typed dataclasses and back: the generic half of the case format.

:func:`build` turns one TOML table into a frozen dataclass, checking its keys against the fields and
each value against the field's type hint (ints are accepted for floats, lists for tuples, nested
dataclasses from sub-tables); every problem is a one-line :class:`CaseError`. Another package's own
validation (``yade_rev.RevSpec``, ``fem.solver.NewtonSettings``, ...) runs in its ``__post_init__``;
its error becomes a CaseError that keeps the message. :func:`table_of` is the inverse (fields whose
value is None are left out, so they must default to None), and :func:`dumps` writes a table as TOML
(tomllib only reads).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from typing import Any, Literal

from cases.errors import CaseError
from fem.errors import FemError
from yade_rev.errors import RevError


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin in (tuple, list):
        return f"list of {_type_name(typing.get_args(tp)[0])}"
    if tp is type(None):
        return "nothing"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return getattr(tp, "__name__", str(tp))


def _coerce_union(value: Any, tp: Any, where: str) -> Any:
    for option in typing.get_args(tp):
        if option is type(None):
            continue
        try:
            return coerce(value, option, where)
        except CaseError:
            continue
    raise CaseError(f"{where} = {value!r}: expected {_type_name(tp)}")


def _coerce_scalar(value: Any, tp: Any, where: str) -> Any:
    if tp is bool and isinstance(value, bool):
        return value
    if tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise CaseError(f"{where} = {value!r}: expected a finite number")
        return float(value)
    if tp is str and isinstance(value, str):
        return value
    if tp not in (bool, int, float, str):
        raise TypeError(f"unsupported field type {tp!r} at {where}")
    raise CaseError(f"{where} = {value!r} ({type(value).__name__}): expected {_type_name(tp)}")


def coerce(value: Any, tp: Any, where: str) -> Any:
    """Return ``value`` checked against type ``tp`` (ints accepted for floats); raise CaseError."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        if value in typing.get_args(tp):
            return value
        raise CaseError(f"{where} = {value!r}: expected one of {_type_name(tp)}")
    if origin in (types.UnionType, typing.Union):
        return _coerce_union(value, tp, where)
    if origin in (tuple, list):
        item = typing.get_args(tp)[0]
        if not isinstance(value, list | tuple):
            raise CaseError(f"{where} = {value!r}: expected a list of {_type_name(item)}")
        items = [coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if dataclasses.is_dataclass(tp):
        return build(tp, value, where)
    return _coerce_scalar(value, tp, where)


def check_keys(data: dict, allowed: typing.Iterable[str], where: str) -> None:
    """Every key of ``data`` is one of ``allowed``."""
    allowed = list(allowed)
    for key in data:
        if key not in allowed:
            raise CaseError(f"unknown key {where + '.' if where else ''}{key}: expected one of {', '.join(allowed)}")


def build(cls: type, data: Any, where: str, **fixed: Any) -> Any:
    """Dataclass ``cls`` from table ``data`` (unknown keys and wrong types are errors); ``fixed`` are
    fields set by the caller, not by the table (e.g. Stepping.n_steps from [loading])."""
    if not isinstance(data, dict):
        raise CaseError(f"[{where}] must be a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init and f.name not in fixed]
    check_keys(data, names, where)
    kwargs = {name: coerce(data[name], hints[name], f"{where}.{name}") for name in names if name in data}
    required = [
        f.name
        for f in dataclasses.fields(cls)
        if f.init and f.name not in fixed and f.name not in data
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if required:
        raise CaseError(f"[{where}] lacks {', '.join(required)}: expected a value for each")
    try:
        return cls(**kwargs, **fixed)
    except CaseError:
        raise
    except (FemError, RevError, ValueError, TypeError) as exc:
        # Another package's own validation: its message names the field and the expected value.
        raise CaseError(f"[{where}] {exc}") from exc


def one_of(value: str, allowed: tuple[str, ...], where: str) -> None:
    if value not in allowed:
        raise CaseError(f"{where} = {value!r}: expected one of {', '.join(allowed)}")


def merged(base: dict, over: dict) -> dict:
    """``over`` laid on ``base``: tables merge key by key, anything else (lists included) replaces."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def positive(value: float | int, where: str, *, strict: bool = True) -> None:
    """Raise CaseError unless ``value`` > 0 (``strict``) or >= 0."""
    if (value <= 0) if strict else (value < 0):
        raise CaseError(f"{where} = {value!r}: expected a {'positive' if strict else 'non-negative'} number")


def table_of(obj: Any, *, skip: typing.Iterable[str] = ()) -> dict:
    """The table of a dataclass (nested dataclasses as sub-tables, tuples as lists, None left out)."""
    out: dict = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.name in skip or value is None:
            if value is None and f.default is not None and f.name not in skip:
                raise TypeError(f"{type(obj).__name__}.{f.name} is None but defaults to {f.default!r}")
            continue
        if dataclasses.is_dataclass(value):
            value = table_of(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[f.name] = value
    return out


# ----------------------------------------------------------------------------------------------
# Writing TOML
# ----------------------------------------------------------------------------------------------
def toml_value(value: Any) -> str:
    """``value`` (bool, int, float, str or a list of them) as TOML text (also for ``--set KEY=VALUE``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _is_table_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else toml_value(key)


def _toml_table(table: dict, prefix: str, lines: list[str]) -> None:
    if prefix:
        lines.append(f"\n[{prefix}]")
    for key, value in table.items():
        if not isinstance(value, dict) and not _is_table_list(value):
            lines.append(f"{_toml_key(key)} = {toml_value(value)}")
    for key, value in table.items():
        sub = f"{prefix}.{_toml_key(key)}" if prefix else _toml_key(key)
        if isinstance(value, dict):
            _toml_table(value, sub, lines)
        elif _is_table_list(value):
            for item in value:
                lines.append(f"\n[[{sub}]]")
                lines.extend(f"{_toml_key(k)} = {toml_value(v)}" for k, v in item.items())


def dumps(data: dict) -> str:
    """A TOML text for a nested table of scalars, lists, tables and arrays of flat tables."""
    lines: list[str] = []
    _toml_table(data, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"
