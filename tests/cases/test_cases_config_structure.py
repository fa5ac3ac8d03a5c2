"""The typed case: built once, its solver preset, validation without loading YADE (the resolved
settings of the shipped cases: test_cases_resolved_settings.py)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from cases.config import CaseError, config_text, list_cases, load_case
from cases.figures import run_case_of
from cases.runner import dem_settings
from cases.solver_preset import DEFAULT_PRESET, PRESETS
from fem.solver import NewtonSettings, Stepping
from tests.cases.helpers import ROOT
from yade_rev.spec import RevSpec


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


CASE = '\n[[boundary]]\nset = "top"\nplaten = "y"\n[[boundary]]\nset = "bottom"\nfix = "xy"\n'


#: The sections and keys a solver preset holds: a shipped case file sets none of them.
NUMERICAL = {value.key for preset in PRESETS.values() for value in preset}


def test_the_case_holds_the_built_objects_once():
    case = load_case("biaxial-undrained", preset="quick")
    assert isinstance(case.rev_spec, RevSpec) and isinstance(case.newton, NewtonSettings)
    assert isinstance(case.stepping, Stepping) and case.stepping.n_steps == case.loading.n_steps == 5
    assert not hasattr(case, "raw") and not hasattr(case, "solver")


def _dotted(table: dict, prefix: str = "") -> set[str]:
    keys: set[str] = set()
    for key, value in table.items():
        keys |= _dotted(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}"}
    return keys


@pytest.mark.parametrize("path", list_cases(), ids=lambda p: p.stem)
def test_a_shipped_case_file_holds_no_numerical_solver_setting(path):
    """Neither the file nor its presets set a key of the solver presets, any [tangent] or [solver] key
    (solver.preset aside) or a base file: the numerics are the preset's."""
    table = tomllib.loads(path.read_text())
    keys = _dotted({k: v for k, v in table.items() if k != "presets"})
    for preset in table.get("presets", {}).values():
        keys |= {k for k in _dotted(preset)}
    numerical = {k for k in keys if k in NUMERICAL or k.split(".")[0] in ("tangent", "solver")} - {"solver.preset"}
    assert not numerical, f"{path.name} sets {sorted(numerical)}"
    assert "base" not in table


def test_a_case_file_without_base_gets_the_preset_and_config_toml_records_it(tmp_path):
    """The solver of a bare case file is the default preset's, not the classes' defaults; strict tightens the
    tolerance; an unknown preset is refused naming the choices; config.toml names the preset."""
    bare = load_case(_write(tmp_path / "c.toml", CASE))
    assert bare.solver_preset == DEFAULT_PRESET and bare.tangent.kind == "secant"
    assert bare.newton.residual_tolerance == 1e-2 and bare.stepping.max_cuts == 6
    assert bare.rev_spec.quasi_static.max_relax_steps == 0 and bare.pool.settle_windows == 10
    shipped = load_case("biaxial-drained-rough")
    assert (shipped.tangent, shipped.newton, shipped.pool.settle_drift) == (
        bare.tangent,
        bare.newton,
        bare.pool.settle_drift,
    )
    strict = load_case(tmp_path / "c.toml", overrides=["solver.preset=strict"])
    assert strict.newton.residual_tolerance == pytest.approx(1e-3) and strict.tangent == bare.tangent
    assert 'preset = "strict"' in config_text(strict)
    with pytest.raises(CaseError, match=r"solver.preset = 'fast': expected one of dem, strict"):
        load_case(tmp_path / "c.toml", overrides=["solver.preset=fast"])
    # A key the case gives wins over the preset's; min_increment drops the preset's max_cuts.
    own = load_case(tmp_path / "c.toml", overrides=["solver.stepping.min_increment=0.01", "solver.max_iterations=7"])
    assert own.stepping.max_cuts is None and own.stepping.smallest_increment == 0.01
    assert own.newton.max_iterations == 7
    # Another tangent takes the rest of the preset as it is.
    forward = load_case(tmp_path / "c.toml", overrides=['tangent.kind="forward"'])
    assert forward.tangent.kind == "forward" and forward.tangent.step_chord is False


def test_the_retired_shipped_base_is_refused_with_the_reason(tmp_path):
    with pytest.raises(CaseError, match=r"the shipped base is gone.*solver.preset"):
        load_case(_write(tmp_path / "c.toml", 'base = "base.toml"\n' + CASE))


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


def test_the_settling_reaches_the_material_and_is_validated():
    """The preset's settling (1e-3 of |P|, up to 10 windows, after a failed attempt) goes to coupling.DemSettings
    as resolved, an override too; values outside their ranges are refused with one line."""
    shipped = dem_settings(load_case("biaxial-drained-lubricated"))
    assert (shipped.settle_drift, shipped.settle_windows, shipped.settle_when) == (1e-3, 10, "failure")
    case = load_case("biaxial-drained-lubricated", overrides=["pool.settle_drift=0.03", 'pool.settle_when="step"'])
    assert (dem_settings(case).settle_drift, dem_settings(case).settle_when) == (0.03, "step")
    with pytest.raises(CaseError, match=r"pool.settle_drift must be a number in \[0, 1\), got 1.5"):
        load_case("biaxial-drained-localising", overrides=["pool.settle_drift=1.5"])
    with pytest.raises(CaseError, match=r"pool.settle_windows = 0: expected a positive number"):
        load_case("biaxial-drained-rough", overrides=["pool.settle_windows=0"])
    with pytest.raises(CaseError, match=r"pool.settle_when = 'always': expected one of step, failure"):
        load_case("biaxial-drained-rough", overrides=['pool.settle_when="always"'])


def test_tangent_step_chord_reaches_the_material_and_needs_the_secant():
    """[tangent] step_chord: off in the preset, on when asked; refused without the secant tangent."""
    assert dem_settings(load_case("biaxial-drained-rough")).step_chord is False
    chord = load_case("biaxial-drained-rough", overrides=["tangent.step_chord=true"])
    assert dem_settings(chord).step_chord is True
    with pytest.raises(CaseError, match=r"tangent.step_chord = true needs tangent.kind = 'secant', got 'forward'"):
        load_case("biaxial-drained-rough", overrides=['tangent.kind="forward"', "tangent.step_chord=true"])


def test_a_run_folder_written_before_the_solver_presets_reads_as_it_ran(tmp_path):
    """Its config.toml names no solver.preset: it settled before every step and measured the drift floor
    wherever it accepted steps at the floor, and it reads back so (a new run folder reads back as written)."""
    (tmp_path / "config.toml").write_text((ROOT / "docs/validation/localising/3x6-Q8/config.toml").read_text())
    old = run_case_of(tmp_path)
    assert (old.pool.drift_floor, old.pool.settle_when, old.newton.floor_acceptance) == (True, "step", 10.0)
    assert old.stepping.min_increment == 2e-4 and old.stepping.max_cuts is None
    (tmp_path / "config.toml").write_text(config_text(load_case("biaxial-drained-rough")))
    assert run_case_of(tmp_path) == load_case("biaxial-drained-rough")
