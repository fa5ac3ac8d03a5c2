"""docs/reference/settings.md is what ``python3 -m cases.reference`` writes from the settings' dataclasses
today (regenerate it with that command, or ``make reference``), and it documents every key a case file holds."""

from __future__ import annotations

import dataclasses
import re

import pytest

from cases import reference
from cases.config import case_table, list_cases, load_case


def test_the_settings_page_is_current():
    written = reference.PAGE.read_text(encoding="utf-8") if reference.PAGE.is_file() else ""
    assert written == reference.page(), (
        f"{reference.PAGE.relative_to(reference.ROOT)} is stale: run `{reference.COMMAND}` (or `make reference`) "
        "and commit the page"
    )


def test_the_page_says_it_is_generated_and_by_which_command():
    first = reference.page().splitlines()[0]
    assert "Generated" in first and f"`{reference.COMMAND}`" in first


def _documented_keys(text: str) -> set[str]:
    """Section.key of every table row of the page (rows of the top level as bare keys)."""
    keys, section = set(), ""
    for line in text.splitlines():
        if line.startswith("## "):
            section = re.sub(r"[`\[\]]", "", line[3:])
        elif row := re.match(r"\| `([a-zA-Z_0-9.]+)` \|", line):
            keys.add(row.group(1) if section == "Top level" else f"{section}.{row.group(1)}")
    return keys


def _case_keys(table: dict, prefix: str = "") -> set[str]:
    out = set()
    for key, value in table.items():
        items = value if key == "boundary" else [value]
        for item in items:
            if isinstance(item, dict):
                out |= _case_keys(item, f"{prefix}{key}.")
            else:
                out.add(f"{prefix}{key}")
    return out


def test_every_key_of_every_shipped_case_is_on_the_page():
    """Every key a resolved case holds (what a run's config.toml writes), section by section, has its row."""
    documented = _documented_keys(reference.page())
    for path in list_cases():
        missing = _case_keys(case_table(load_case(path))) - documented
        assert not missing, f"{path.name}: keys without a row on the reference page: {sorted(missing)}"
    assert {"base", "mesh.file", "solver.stepping.target_dF", "rev.quasi_static.max_relax_steps"} <= documented


def test_every_section_has_its_unit_column_filled_for_numbers():
    """A number's unit is given ('-' when it has none), but for the REV's seed."""
    for section in reference.SECTIONS:
        for key, kind, _default, unit, _meaning in reference.rows(section):
            if re.search(r"\b(float|int)\b", kind) and key != "`seed`":
                assert unit, f"{section.header} {key} ({kind}) has no unit: open its docstring with [unit] or [-]"


def test_a_field_without_a_docstring_is_refused_by_name():
    @dataclasses.dataclass(frozen=True)
    class Settings:
        documented: int = 1
        """[steps] A documented field."""
        bare: float = 0.5

    with pytest.raises(reference.UndocumentedSetting, match=r"Settings\.bare has no docstring"):
        reference.rows(reference.Section("[x]", Settings))


def test_check_reports_a_stale_page_and_write_makes_it_current(tmp_path, capsys):
    page = tmp_path / "settings.md"
    page.write_text(reference.page().replace("Coulomb", "Mohr"), encoding="utf-8")
    assert reference.main(["--check", "--out", str(page)]) == 1
    assert f"run `{reference.COMMAND}`" in capsys.readouterr().err
    assert reference.main(["--out", str(page)]) == 0
    assert reference.main(["--check", "--out", str(page)]) == 0
    assert page.read_text(encoding="utf-8") == reference.page()
