"""The case file's reference page, written from the settings' dataclasses, and the shipped cases' resolved settings.

Every key of a case file is a field of a frozen dataclass (:mod:`cases.sections`, ``yade_rev.RevSpec`` and
``QuasiStatic``, ``fem.settings.NewtonSettings`` and ``Stepping``). Each field carries its meaning in an
attribute docstring, the string right under it, which opens with its unit in brackets where one applies
(``[steps] ...``; ``[-]`` for a dimensionless number); its type and default come from the field itself.
:func:`page` turns them into docs/reference/settings.md, one table per section in the order of a case file.

:func:`resolved_settings` is every setting each shipped case (and each of its presets) resolves to, with the
DemSettings and pool options the runner gives coupling.DemMaterial: the golden file of tests/cases, which a change
of a default or of a case file must update on purpose. :func:`differences` names what changed.

    python3 -m cases.reference                    # writes docs/reference/settings.md (make reference)
    python3 -m cases.reference --check            # exits 1 when that page is not what the code gives
    python3 -m cases.reference --golden FILE      # writes the shipped cases' resolved settings to FILE
    python3 -m cases.reference --golden FILE --check
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import json
import re
import sys
import textwrap
import types
import typing
from pathlib import Path
from typing import Any

from cases.config import RETIRED
from cases.dem_sections import POOLS, TANGENTS, PoolConfig, TangentConfig
from cases.golden import differences, golden_text, resolved_settings
from cases.schema import toml_value
from cases.sections import (
    COMPONENTS,
    DIRECT_PATHS,
    ELEMENTS,
    MATERIALS,
    REGULARISATIONS,
    SHEAR_CONTROLS,
    BoundaryConfig,
    DirectConfig,
    LoadingConfig,
    MaterialConfig,
    MeshConfig,
    OutputConfig,
    RegularisationConfig,
    SelectiveConfig,
)
from cases.solver_preset import DEFAULT_PRESET, PRESETS, PURPOSE
from coupling.settings import DemSettings
from coupling.tangent import DEFAULT_DELTA
from fem.settings import CRITERIA, LINE_SEARCH_RULES, PREDICTORS, RESIDUAL_NORMS, NewtonSettings, Stepping
from yade_rev.spec import ENGINES, KNOWN_EFFECTS, QuasiStatic, RevSpec

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "reference" / "settings.md"
COMMAND = "python3 -m cases.reference"
#: The unit that opens a field's docstring: ``[stress units of the case] The pressure ...``.
UNIT = re.compile(r"\[([^\]]*)\]\s*")


class UndocumentedSetting(TypeError):
    """A field of a settings dataclass without the attribute docstring its reference row is made of."""


@dataclasses.dataclass(frozen=True)
class Section:
    """One table of a case file: its header, the dataclass its keys are the fields of, what a user should know."""

    header: str
    cls: type
    note: str = ""
    skip: tuple[str, ...] = ()
    extra: tuple[tuple[str, str, str, str, str], ...] = ()  # rows of keys that are no field of ``cls``


SECTIONS = (
    Section("[mesh]", MeshConfig),
    Section(
        "[[boundary]]",
        BoundaryConfig,
        "One `[[boundary]]` table per condition, at least one, exactly one of them a platen. A set and a "
        "component carry at most one condition; the source set of a periodic pair carries none of its own.",
    ),
    Section("[loading]", LoadingConfig),
    Section("[rev]", RevSpec),
    Section(
        "[rev.quasi_static]",
        QuasiStatic,
        "The strain of an increment is the largest absolute entry of F_new F_old^-1 - I.",
    ),
    Section("[tangent]", TangentConfig),
    Section(
        "[solver]",
        NewtonSettings,
        "The defaults below are the classes' own, for a smooth material; a case's numerical settings come "
        "from its solver preset ([Solver presets](#solver-presets)), laid under the case file.",
        extra=(
            (
                "`preset`",
                "string (" + ", ".join(PRESETS) + ")",
                f'`"{DEFAULT_PRESET}"`',
                "",
                "The solver preset whose numerical settings are laid under the case file.",
            ),
        ),
    ),
    Section(
        "[solver.stepping]",
        Stepping,
        "The number of steps is `loading.n_steps` (a `solver.stepping.n_steps` key is refused). Increments "
        "are in load factor, 0 to 1 over the whole loading.",
        skip=("n_steps",),
    ),
    Section("[pool]", PoolConfig),
    Section("[selective]", SelectiveConfig),
    Section(
        "[output]",
        OutputConfig,
        "Give `field_steps` or `field_strains`, not both (neither: the middle and the last step); an override "
        "of one (`--set`, a preset) drops the other.",
    ),
    Section("[direct]", DirectConfig),
    Section("[material]", MaterialConfig),
    Section("[regularisation]", RegularisationConfig, "[How D sets the band's width](../theory/second-gradient.md)."),
)

#: The values a string field (or a list's items) may take, from the constants that validate them.
CHOICES: dict[tuple[type, str], tuple[str, ...]] = {
    (MeshConfig, "element"): ELEMENTS,
    (BoundaryConfig, "fix"): ("x", "y", "xy"),
    (BoundaryConfig, "platen"): tuple(COMPONENTS),
    (BoundaryConfig, "isochoric"): tuple(COMPONENTS),
    (RevSpec, "effects"): KNOWN_EFFECTS,
    (RevSpec, "engine"): ENGINES,
    (TangentConfig, "kind"): TANGENTS,
    (NewtonSettings, "line_search_rule"): LINE_SEARCH_RULES,
    (NewtonSettings, "criterion"): CRITERIA,
    (NewtonSettings, "predictor"): PREDICTORS,
    (NewtonSettings, "residual_norm"): RESIDUAL_NORMS,
    (PoolConfig, "kind"): POOLS,
    (DirectConfig, "path"): DIRECT_PATHS,
    (DirectConfig, "shear"): SHEAR_CONTROLS,
    (MaterialConfig, "kind"): MATERIALS,
    (RegularisationConfig, "kind"): REGULARISATIONS,
}

#: What an unset key means where the case leaves the value to coupling.DemSettings.
UNSET_MEANS: dict[tuple[type, str], Any] = {
    (TangentConfig, "delta"): DEFAULT_DELTA,
    (TangentConfig, "max_dF"): DemSettings().max_increment,
}

TOP_LEVEL = (
    ("base", "string", "unset", "A file, next to this one or among the shipped cases, whose tables this file "
     "overrides key by key (tables merge, lists such as `[[boundary]]` replace). A base holds no presets."),
    ("name", "string", "the file's name", "The case's name: the default run folder is `runs/NAME`; letters, "
     "digits, `.`, `_`, `-`."),
    ("description", "string", '`""`', "One line on what the case is, for listings and reports."),
)  # fmt: skip


# ----------------------------------------------------------------------------------------------
# The reference page
# ----------------------------------------------------------------------------------------------
def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass's fields (the string right under each), by field name."""
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    docs = {}
    for node, after in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def unit_and_meaning(doc: str) -> tuple[str, str]:
    """A field docstring's unit (its opening ``[...]``, else "") and meaning."""
    match = UNIT.match(doc)
    return (match.group(1), doc[match.end() :]) if match else ("", doc)


def type_text(tp: Any, choices: tuple[str, ...] | None = None) -> str:
    """A type hint in a user's words: ``float``, ``int``, ``bool``, ``string``, ``list of float``, ``table``."""
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        return " or ".join(type_text(a, choices) for a in typing.get_args(tp) if a is not type(None))
    if origin in (tuple, list):
        return "list of " + type_text(typing.get_args(tp)[0], choices).removeprefix("one of ")
    if dataclasses.is_dataclass(tp):
        return "table"
    if tp is str and choices:
        return "one of " + ", ".join(f'`"{c}"`' for c in choices)
    return {str: "string"}.get(tp, getattr(tp, "__name__", str(tp)))


def default_text(cls: type, f: dataclasses.Field) -> str:
    """A field's default as the TOML a case file would give (or "required", "unset", "table")."""
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "required"
    if value is None:
        means = UNSET_MEANS.get((cls, f.name))
        return "unset" if means is None else f"unset (`{toml_value(means)}`)"
    if dataclasses.is_dataclass(value):
        return "table"
    return f"`{toml_value(value)}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def rows(section: Section) -> list[tuple[str, str, str, str, str]]:
    """(key, type, default, unit, meaning) of each key of a section; raises UndocumentedSetting."""
    cls = section.cls
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    out = list(section.extra)
    for f in dataclasses.fields(cls):
        if not f.init or f.name in section.skip:
            continue
        if not docs.get(f.name):
            raise UndocumentedSetting(
                f"{cls.__module__}.{cls.__qualname__}.{f.name} has no docstring: expected a string right under "
                f'the field, e.g. "[steps] What it does."'
            )
        unit, meaning = unit_and_meaning(docs[f.name])
        kind = type_text(hints[f.name], CHOICES.get((cls, f.name)))
        out.append((f"`{f.name}`", kind, default_text(cls, f), unit, meaning))
    return out


def _table(lines: list[str], body: typing.Iterable[tuple[str, ...]]) -> None:
    lines += ["| Key | Type | Default | Unit | Meaning |", "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in body]
    lines.append("")


def _summary(cls: type) -> str:
    """The first paragraph of a class's docstring, on one line."""
    return " ".join(inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0].split()).replace("``", "`")


def page() -> str:
    """The text of docs/reference/settings.md."""
    lines = [
        f"_Generated from the settings' dataclasses by `{COMMAND}` (`make reference`): edit the field "
        "docstrings, not this page._",
        "",
        "# Case-file settings",
        "",
        "Every key a case file may hold, section by section in the order of a case file, with its type, its "
        "default (the value when neither the solver preset, the file, its base, a preset nor `--set` gives one), "
        "its unit and "
        "its meaning. How to write a case file: [the user guide](../user-guide/case-files.md).",
        "",
        "Units are the case's own, used consistently: lengths those of the mesh and of the discs, stresses "
        "those of `rev.sigma0` (in 2D a force per length). `x rev.sigma0` marks a multiple of the "
        "consolidation pressure, `-` a dimensionless number; a unit such as `- (entry of F)` says what the "
        "number measures. A case file's values are read in this order, each overriding the one before: "
        "the solver preset, the base file, the case file, the case's preset (`--preset NAME`), the overrides "
        "(`--set KEY=VALUE`).",
        "",
        "## Top level",
        "",
    ]
    _table(lines, [(f"`{key}`", kind, default, "", meaning) for key, kind, default, meaning in TOP_LEVEL])
    for section in SECTIONS:
        cls = section.cls
        lines += [f"## `{section.header}`", "", f"{_summary(cls)} (`{cls.__module__}.{cls.__qualname__}`)"]
        lines += ["", section.note, ""] if section.note else [""]
        _table(lines, rows(section))
    lines += solver_preset_lines()
    lines += [
        "## `[presets.NAME]`",
        "",
        "A named set of overrides, applied by `--preset NAME` before any `--set`: each key is a dotted key of "
        'the sections above, written dotted (`"rev.n_discs" = 100`) or nested (`rev.n_discs = 100`). '
        "`[[boundary]]` cannot be overridden; a base file holds no presets.",
        "",
        "## Retired keys",
        "",
        "Refused with the reason (a run folder written before they changed says which):",
        "",
        "| Key | Why |",
        "|---|---|",
        *(f"| `{key}` | {_cell(why)} |" for key, why in RETIRED.items()),
    ]
    return "\n".join(lines) + "\n"


def solver_preset_lines() -> list[str]:
    """The page's table of the solver presets: every key, its value in each preset, and why."""
    names = list(PRESETS)
    lines = [
        "## Solver presets",
        "",
        "`solver.preset` names the numerical settings laid under a case file (cases/solver_preset.py); a "
        "key the case file, its preset or `--set` gives wins. "
        + " ".join(f"`{name}`: {PURPOSE[name]}." for name in names),
        "",
        "| Key | " + " | ".join(f"`{name}`" for name in names) + " | Why |",
        "|---|" + "---|" * len(names) + "---|",
    ]
    values = {name: {v.key: v.value for v in PRESETS[name]} for name in names}
    for value in PRESETS[DEFAULT_PRESET]:
        cells = " | ".join(f"`{toml_value(values[name][value.key])}`" for name in names)
        lines.append(f"| `{value.key}` | {cells} | {_cell(value.reason)} |")
    return [*lines, ""]


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------
def _write_or_check(path: Path, text: str, check: bool, command: str) -> int:
    if not check:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        sys.stdout.write(f"wrote {path}\n")
        return 0
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        sys.stdout.write(f"{path} is up to date\n")
        return 0
    sys.stderr.write(f"{path} is stale: run `{command}`\n")
    return 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=COMMAND, description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=PAGE, help=f"the page to write (default {PAGE.relative_to(ROOT)})")
    parser.add_argument("--golden", type=Path, metavar="FILE", help="write the shipped cases' resolved settings")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 when the file is stale")
    args = parser.parse_args(argv)
    if args.golden is None:
        return _write_or_check(args.out, page(), args.check, COMMAND)
    now = resolved_settings()
    if args.check and args.golden.is_file():
        for line in differences(json.loads(args.golden.read_text(encoding="utf-8")), now):
            sys.stderr.write(line + "\n")
    return _write_or_check(args.golden, golden_text(now), args.check, f"{COMMAND} --golden {args.golden}")


if __name__ == "__main__":
    raise SystemExit(main())
