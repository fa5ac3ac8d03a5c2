"""The ``--set KEY=VALUE`` syntax of the command line and of presets: dotted keys, TOML values."""

from __future__ import annotations

import tomllib
from typing import Any

from cases.errors import CaseError
from cases.schema import toml_value
from yade_rev.spec import QuasiStatic


def parse_value(text: str) -> Any:
    """An override's value as TOML (``100``, ``0.5``, ``true``, ``"forward"``, ``[1, 2]``); else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_override(item: str) -> tuple[str, Any]:
    """``"rev.n_discs=100"`` -> ``("rev.n_discs", 100)``."""
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise CaseError(f"override {item!r}: expected KEY=VALUE with a dotted key, e.g. rev.n_discs=100")
    return key, parse_value(value.strip())


def relaxation_overrides(protocol: QuasiStatic) -> tuple[str, str]:
    """The ``--set`` text that gives a case the relaxation of ``protocol`` (its min and max_relax_steps), e.g.
    ``relaxation_overrides(QuasiStatic())`` for yade_rev's default relaxation, ``.loading_only()`` for none."""
    return tuple(
        f"rev.quasi_static.{name}={toml_value(getattr(protocol, name))}"
        for name in ("min_relax_steps", "max_relax_steps")
    )
