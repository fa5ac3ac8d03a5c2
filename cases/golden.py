"""The shipped cases' resolved settings: every field of every case and preset, for the golden file of
tests/cases (``python3 -m cases.reference --golden tests/cases/data/resolved-settings.json`` writes it), and
the differences of two such tables named by case, preset and dotted key."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from cases import build
from cases.config import CaseConfig, list_cases, load_case, read_table
from cases.runner import dem_settings, pool_options


def entry_name(case: str, preset: str | None) -> str:
    """The golden file's key of a case and preset: the command-line words that give it."""
    return case if preset is None else f"{case} --preset {preset}"


def resolved(case: CaseConfig) -> dict:
    """Every field of every dataclass ``case`` resolves to, the REV's cache key, and what the runner gives its
    coupling.DemMaterial for its mesh's Gauss points (the DemSettings and the pool options), as JSON types
    (tuples as lists)."""
    mesh = build.make_mesh(case)
    fields = {f.name: getattr(case, f.name) for f in dataclasses.fields(case) if f.compare}
    table = {
        name: [dataclasses.asdict(v) for v in value] if isinstance(value, tuple) else dataclasses.asdict(value)
        for name, value in fields.items()
        if not isinstance(value, str)
    }
    out = {
        "name": case.name,
        "description": case.description,
        **table,
        "rev_key": case.rev_spec.key(),
        "homogeneous": case.homogeneous,
        "dem_settings": settings_table(dem_settings(case, mesh)),
        "pool_options": pool_options(case, mesh.n_gauss_points),
    }
    return json.loads(json.dumps(out))


def settings_table(settings) -> dict:
    """A coupling.DemSettings as a table; of its selective settings all but the neighbours (the mesh's)."""
    table = dataclasses.asdict(settings)
    if table["selective"] is not None:
        del table["selective"]["neighbours"]
    return table


def resolved_settings() -> dict[str, dict]:
    """:func:`resolved` of every shipped case and of each of its presets, by :func:`entry_name`."""
    out = {}
    for path in list_cases():
        for preset in (None, *read_table(path).get("presets", {})):
            out[entry_name(path.stem, preset)] = resolved(load_case(path, preset=preset))
    return out


def golden_text(settings: dict[str, dict]) -> str:
    return json.dumps(settings, indent=1, sort_keys=True) + "\n"


def _leaves(value: Any, prefix: str = "") -> dict[str, Any]:
    """The dotted keys of a nested table and their values (list items as KEY[i])."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in _leaves(item, f"{prefix}.{key}").items()}
    if isinstance(value, list) and any(isinstance(item, dict | list) for item in value):
        return {k: v for i, item in enumerate(value) for k, v in _leaves(item, f"{prefix}[{i}]").items()}
    return {prefix.lstrip("."): value}


def _same(a: Any, b: Any) -> bool:
    # 1000 is not 1000.0 (a REV's cache key tells them apart), nor True 1.
    return type(a) is type(b) and (a == b if not isinstance(a, list) else len(a) == len(b) and all(map(_same, a, b)))


def differences(golden: dict[str, dict], now: dict[str, dict]) -> list[str]:
    """One line per entry (case and preset) and dotted key whose value differs, is new or is gone."""
    out = []
    for entry in sorted(set(golden) | set(now)):
        if entry not in now or entry not in golden:
            out.append(f"{entry}: {'no longer shipped' if entry not in now else 'not in the golden file'}")
            continue
        old, new = _leaves(golden[entry]), _leaves(now[entry])
        for key in sorted(set(old) | set(new)):
            if key not in new:
                out.append(f"{entry}: {key} is gone (was {old[key]!r})")
            elif key not in old:
                out.append(f"{entry}: {key} is new ({new[key]!r})")
            elif not _same(old[key], new[key]):
                out.append(f"{entry}: {key} = {new[key]!r}, the golden file has {old[key]!r}")
    return out
