"""Every shipped case, and each of its presets, resolves to the settings of the golden file
tests/cases/data/resolved-settings.json: every field of every dataclass the case resolves to (mesh,
boundary conditions, loading, REV and its quasi-static protocol, tangent, Newton, stepping, pool, output,
direct DEM), the REV's cache key, and what the runner gives its coupling.DemMaterial (the DemSettings and
the pool options). A change of a default, of base.toml or of a case file shows here, named by case, preset
and key.

When the change is meant, regenerate the golden file from the current code and commit it with the change:

    python3 -m cases.reference --golden tests/cases/data/resolved-settings.json
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from cases import golden as settings
from cases import reference

GOLDEN = Path(__file__).parent / "data" / "resolved-settings.json"
REGENERATE = f"{reference.COMMAND} --golden {GOLDEN.relative_to(reference.ROOT)}"


@pytest.fixture(scope="module")
def now() -> dict:
    return settings.resolved_settings()


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(GOLDEN.read_text(encoding="utf-8"))


def test_shipped_cases_resolve_to_the_golden_settings(golden, now):
    diff = settings.differences(golden, now)
    assert not diff, (
        "resolved settings differ from the golden file:\n  " + "\n  ".join(diff) + "\n"
        f"if the change is meant, run `{REGENERATE}` and commit the file"
    )


def test_the_golden_file_is_what_the_command_writes(golden, now):
    """The same text (key order, indentation), so that a regenerated file's diff shows only what changed."""
    assert GOLDEN.read_text(encoding="utf-8") == settings.golden_text(now), f"run `{REGENERATE}`"


def test_the_golden_holds_every_shipped_case_and_preset(golden):
    assert {"oedometer", "oedometer --preset quick", "biaxial-drained-localising --preset medium"} <= set(golden)
    for entry in golden.values():
        assert {"rev_spec", "newton", "stepping", "dem_settings", "pool_options", "rev_key"} <= set(entry)
        assert "quasi_static" in entry["rev_spec"] and "tangent" in entry["dem_settings"]
        assert "pool" in entry["pool_options"]


def test_the_comparison_reports_any_changed_value_by_case_preset_and_key(golden, now):
    """The comparison can fail: one resolved value changed in memory, a type, a new and a lost setting,
    a lost list item and a lost case are each named."""
    changed = copy.deepcopy(now)
    quick = changed["oedometer --preset quick"]
    quick["stepping"]["min_increment"] = 0.04
    changed["biaxial-undrained"]["rev_spec"]["kappa"] = int(golden["biaxial-undrained"]["rev_spec"]["kappa"])
    changed["biaxial-drained-rough"]["newton"]["new_setting"] = 1
    del changed["biaxial-drained-rough --preset quick"]["dem_settings"]["step_chord"]
    changed["oedometer"]["boundary"].pop()
    del changed["biaxial-drained-localising --preset coarse"]
    old = golden["oedometer --preset quick"]["stepping"]["min_increment"]
    diff = settings.differences(golden, changed)
    assert f"oedometer --preset quick: stepping.min_increment = 0.04, the golden file has {old!r}" in diff
    assert "biaxial-undrained: rev_spec.kappa = 1000, the golden file has 1000.0" in diff
    assert "biaxial-drained-rough: newton.new_setting is new (1)" in diff
    assert "biaxial-drained-rough --preset quick: dem_settings.step_chord is gone (was False)" in diff
    assert any(line.startswith("oedometer: boundary[3].") and "is gone" in line for line in diff)
    assert "biaxial-drained-localising --preset coarse: no longer shipped" in diff
    assert settings.differences(golden, now) == []


def test_the_golden_check_command_fails_on_a_stale_file(tmp_path, golden, capsys):
    stale = copy.deepcopy(golden)
    stale["oedometer"]["newton"]["max_iterations"] += 1
    path = tmp_path / "golden.json"
    path.write_text(settings.golden_text(stale), encoding="utf-8")
    assert reference.main(["--golden", str(path), "--check"]) == 1
    assert "oedometer: newton.max_iterations = 20, the golden file has 21" in capsys.readouterr().err
    assert reference.main(["--golden", str(path)]) == 0
    assert json.loads(path.read_text(encoding="utf-8")) == settings.resolved_settings()
