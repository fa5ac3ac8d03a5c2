"""The typed case: built once, its shared base file, validation without loading YADE (the resolved
settings of the shipped cases: test_cases_resolved_settings.py)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from cases.config import CaseError, list_cases, load_case
from cases.runner import dem_settings
from fem.solver import NewtonSettings, Stepping
from tests.cases.helpers import ROOT
from yade_rev.spec import RevSpec

#: The four cases of the paper, which share base.toml.
PAPER = ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained")


def test_the_case_holds_the_built_objects_once():
    case = load_case("biaxial-undrained", preset="quick")
    assert isinstance(case.rev_spec, RevSpec) and isinstance(case.newton, NewtonSettings)
    assert isinstance(case.stepping, Stepping) and case.stepping.n_steps == case.loading.n_steps == 5
    assert not hasattr(case, "raw") and not hasattr(case, "solver")


def test_the_shared_block_lives_in_the_base_file():
    """The four case files name base.toml; it is not a case; the cases set no rev, and none of base.toml's
    tangent and pool settings (the rough case adds its settling of collapsing REVs and the step chord)."""
    assert "base" not in [p.stem for p in list_cases()]
    base = tomllib.loads((ROOT / "cases" / "base.toml").read_text())
    for name in PAPER:
        text = (ROOT / "cases" / f"{name}.toml").read_text()
        assert 'base = "base.toml"' in text
        assert "[rev]" not in text, f"{name}.toml repeats [rev]"
        for section in ("tangent", "pool"):
            repeated = set(tomllib.loads(text).get(section, {})) & set(base[section])
            assert not repeated, f"{name}.toml repeats base.toml's {section} settings {sorted(repeated)}"
    with pytest.raises(CaseError, match="unknown case 'base'"):
        load_case("base")


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


CASE = '\n[[boundary]]\nset = "top"\nplaten = "y"\n[[boundary]]\nset = "bottom"\nfix = "xy"\n'


def test_a_case_file_overrides_its_base_key_by_key(tmp_path):
    _write(tmp_path / "shared.toml", '[solver]\nmax_iterations = 7\ncriterion = "residual"\n[rev]\nn_discs = 60\n')
    case = load_case(_write(tmp_path / "c.toml", 'base = "shared.toml"\n[solver]\nmax_iterations = 9\n' + CASE))
    assert case.newton.max_iterations == 9 and case.newton.criterion == "residual" and case.rev_spec.n_discs == 60


@pytest.mark.parametrize(
    ("base", "message"),
    [
        ('base = "c.toml"\n', "includes itself"),
        ('[presets.quick]\n"rev.n_discs" = 50\n', "a base file holds no [presets]"),
        ("[rev]\nn_dics = 5\n", "unknown key rev.n_dics"),
    ],
)
def test_bad_base_files_are_refused(tmp_path, base, message):
    _write(tmp_path / "shared.toml", base)
    with pytest.raises(CaseError, match=message.replace("[", r"\[")):
        load_case(_write(tmp_path / "c.toml", 'base = "shared.toml"\n' + CASE))
    with pytest.raises(CaseError, match="no such file"):
        load_case(_write(tmp_path / "d.toml", 'base = "nowhere.toml"\n' + CASE))


def test_validating_a_case_does_not_load_yade():
    code = (
        "import sys\n"
        "from cases.config import load_case, config_text\n"
        "for preset in (None, 'quick'):\n"
        "    config_text(load_case('biaxial-drained-rough', preset=preset))\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'yade'))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_pool_settle_drift_reaches_the_material_and_is_validated():
    """[pool] settle_drift and settle_windows go to coupling.DemSettings as the case gives them (0: no
    settling); a value outside [0, 1) is refused."""
    assert dem_settings(load_case("biaxial-drained-lubricated")).settle_drift == 0.0
    assert dem_settings(load_case("biaxial-drained-rough", preset="quick")).settle_drift == 0.0
    case = load_case("biaxial-drained-lubricated", overrides=["pool.settle_drift=0.03"])
    assert dem_settings(case).settle_drift == 0.03
    assert dem_settings(load_case("biaxial-drained-localising")).settle_drift == 0.02  # shipped
    rough = dem_settings(load_case("biaxial-drained-rough"))  # shipped: up to 10 windows (a collapse)
    assert (rough.settle_drift, rough.settle_windows) == (1e-3, 10)
    with pytest.raises(CaseError, match=r"pool.settle_drift must be a number in \[0, 1\), got 1.5"):
        load_case("biaxial-drained-localising", overrides=["pool.settle_drift=1.5"])
    assert dem_settings(case).settle_windows == 1  # the default: one window
    windows = load_case("biaxial-drained-rough", overrides=["pool.settle_drift=0.03", "pool.settle_windows=8"])
    assert dem_settings(windows).settle_windows == 8
    with pytest.raises(CaseError, match=r"pool.settle_windows = 0: expected a positive number"):
        load_case("biaxial-drained-rough", overrides=["pool.settle_windows=0"])


def test_tangent_step_chord_reaches_the_material_only_where_shipped_and_needs_the_secant():
    """[tangent] step_chord: on in the rough case file (both presets), off elsewhere; refused without "secant"."""
    assert dem_settings(load_case("biaxial-drained-rough")).step_chord is True
    assert dem_settings(load_case("biaxial-drained-rough", preset="quick")).step_chord is True
    for name in ("biaxial-drained-lubricated", "biaxial-undrained", "oedometer", "biaxial-drained-localising"):
        assert dem_settings(load_case(name)).step_chord is False, name
    with pytest.raises(CaseError, match=r"tangent.step_chord = true needs tangent.kind = 'secant', got 'forward'"):
        load_case("biaxial-drained-rough", overrides=['tangent.kind="forward"'])
