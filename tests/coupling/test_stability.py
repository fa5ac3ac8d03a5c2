"""Hard cases stay stable: a rough platen past its peak, a load step too large for the REVs,
a dense sample sheared undrained (strong dilatancy), an absurd increment asked of a REV.

One Q8 element (4 Gauss points) of 64-disc REVs on the in-process pool, the rough-platen quarter: u_x = 0
and the platen on top, symmetry right and bottom, the follower pressure sigma0 on the left. Each test
asserts the run completes with no NaN reaching the FEM; the companions show the same case without the
mechanism under test.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coupling import DemMaterial, DemSettings
from fem.boundary import Dirichlet, IsochoricSide, Periodic, Pressure
from fem.errors import ConvergenceError, MaterialFailure
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve
from tests.coupling.tolerances import (
    BEFORE_ROUGH_COMPLETED_RATIO,
    BEFORE_ROUGH_RATIO,
    BEFORE_UNDRAINED_RATIO,
    FORWARD_NOISY_DELTA_RUNS,
    NOISY_DELTA_RUNS,
    ROUGH_RUNS,
    UNDRAINED_RUNS,
)

#: The rough-platen case's Newton settings (as its case file had them before the solver preset).
ROUGH = NewtonSettings(
    residual_tolerance=1e-2, criterion="residual", max_iterations=20, predictor="tangent", tangent_on_demand=True,
    line_search=True, line_search_rule="residual", acceptable_residual=2e-2, stall_iterations=4, trust_radius=4.5e-3,
)  # fmt: skip
#: The settings shipped before (forward tangent, du . r line search, stall after 2 iterates, no trust region).
BEFORE = dataclasses.replace(ROUGH, max_iterations=12, line_search_rule="energy", stall_iterations=2, trust_radius=None)


def _rough(material, sigma0: float, strain: float) -> Problem:
    mesh = rectangle(1.0, 1.0, 1, 1, element="Q8")
    conditions = (
        Dirichlet("right", 0, 0.0),
        Dirichlet("bottom", 1, 0.0),
        Dirichlet("top", 1, -strain),
        Dirichlet("top", 0, 0.0),
        Pressure("left", initial=sigma0),
    )
    return Problem(mesh, material, conditions, initial_stress=-sigma0 * np.eye(2))


def _undrained(material, sigma0: float, strain: float) -> Problem:
    """The undrained case's element: lubricated platens, the sides a periodic pair moved apart at constant area."""
    mesh = rectangle(1.0, 1.0, 1, 1, element="Q8")
    conditions = (
        Dirichlet("bottom", 1, 0.0),
        Dirichlet("top", 1, -strain),
        Periodic("left", "right", (IsochoricSide(strain, 1.0, 1.0, 1.0), 0.0)),
        Dirichlet("bottom-left", 0, 0.0),
    )
    return Problem(mesh, material, conditions, initial_stress=-sigma0 * np.eye(2))


def _solve(
    spec, cache, settings, stepping, tangent, strain=0.02, max_increment=5e-3, delta=None, case=_rough, **options
):
    dem = DemSettings(tangent=tangent, max_increment=max_increment, delta=delta, **options)
    with DemMaterial(spec, 4, dem, pool="inprocess", cache_dir=cache) as material:
        result = solve(case(material, spec.sigma0, strain), stepping, settings)
        return result, material.stats.total.runs


def _finite(result) -> bool:
    return all(np.all(np.isfinite(f.P)) and np.all(np.isfinite(f.F)) for f in result.fields)


@pytest.fixture(scope="module")
def rough_shipped(small_spec, rev_cache):
    """The rough element to 2 % with the shipped settings: (result, REV runs), once for its two tests."""
    stepping = Stepping(n_steps=10, min_increment=1 / 160, target_dF=2.5e-3)
    return _solve(small_spec, rev_cache, ROUGH, stepping, "secant")


def test_the_rough_platen_goes_past_its_peak_to_two_percent(small_spec, rough_shipped):
    result, runs = rough_shipped
    assert result.state.load_factor == 1.0 and _finite(result)
    ratio = [abs(f.P[:, 1, 1].mean() / f.P[:, 0, 0].mean()) for f in result.fields]
    assert int(np.argmax(ratio)) < len(ratio) - 1, "the stress ratio peaks before the end"
    assert runs < ROUGH_RUNS, runs
    # Every step records the floor its REVs' measured noise makes: far below the tolerance.
    floors = np.array([record.floor for record in result.history])
    assert np.all(floors > 0) and floors.max() < ROUGH.residual_tolerance, floors


@pytest.mark.slow  # the drift floor is off in the solver presets
def test_revs_that_do_not_relax_measure_their_drift_as_the_floor_of_every_step(small_spec, rev_cache):
    """The shipped rough protocol (no relaxation, drift_floor, floor_acceptance = 3) to 1 %: without
    relaxation the REVs measure no noise, so every step's floor is the committed states' drift over
    min_steps, > 0 at every step, and each distinct committed state costs
    one drift run per step."""
    spec = dataclasses.replace(small_spec, quasi_static=small_spec.quasi_static.loading_only())
    settings = dataclasses.replace(ROUGH, floor_acceptance=3.0)
    stepping = Stepping(n_steps=5, min_increment=1 / 80, target_dF=2.5e-3)
    runs = {}
    for drift_floor in (True, False):
        result, runs[drift_floor] = _solve(
            spec, rev_cache, settings, stepping, "secant", strain=0.01, drift_floor=drift_floor
        )
        assert result.state.load_factor == 1.0 and _finite(result)
        floors = np.array([record.floor for record in result.history])
        if drift_floor:
            assert np.all(floors > 0) and floors.max() < settings.floor_acceptance_cap, floors
            steps = len(result.history)
        else:
            assert not np.any(floors), floors
    # One drift run per committed state and step: the reference's (shared by the 4 points) and then 4.
    assert runs[True] - runs[False] == 1 + 4 * (steps - 1), (runs, steps)


@pytest.mark.slow
def test_companion_the_settings_of_before_stop_or_pay_far_more_runs(small_spec, rev_cache, rough_shipped):
    """Without the secant tangent, trust region, residual line search and step sizing the same run either
    stops short of 2 % or pays far more REV runs (tolerances.BEFORE_ROUGH_RATIO says what was measured).
    Asserted against the shipped settings' runs in the same session: a count does not carry from one machine
    to another."""
    stepping = Stepping(n_steps=10, min_increment=1 / 160)
    settings = DemSettings(tangent="forward", max_increment=5e-3)
    with DemMaterial(small_spec, 4, settings, pool="inprocess", cache_dir=rev_cache) as material:
        try:
            solve(_rough(material, small_spec.sigma0, 0.02), stepping, BEFORE)
            completed = True
        except ConvergenceError:
            completed = False
        runs = material.stats.total.runs
    _, shipped_runs = rough_shipped
    assert runs > BEFORE_ROUGH_RATIO * shipped_runs, (runs, shipped_runs)
    assert not completed or runs > BEFORE_ROUGH_COMPLETED_RATIO * shipped_runs, (completed, runs, shipped_runs)


def test_a_load_step_too_large_for_the_revs_is_cut_and_recovered(small_spec, rev_cache):
    """One step of 2 % axial strain: its first Newton iterate asks some point for more than max_dF (5e-3),
    which the material refuses before any REV run; the solver cuts the step and goes on to the end."""
    stepping = Stepping(n_steps=1, min_increment=1 / 64, target_dF=2.5e-3)
    result, _ = _solve(small_spec, rev_cache, ROUGH, stepping, "secant")
    assert result.state.load_factor == 1.0 and _finite(result)
    assert result.history[0].cuts >= 1


def test_companion_without_cuts_the_large_step_stops_cleanly(small_spec, rev_cache):
    """The same step with no cut allowed: the run stops with a reason and nothing converged, no NaN."""
    with pytest.raises(ConvergenceError, match="min_increment") as stopped:
        _solve(small_spec, rev_cache, ROUGH, Stepping(n_steps=1, min_increment=1.0), "secant")
    assert stopped.value.history == [] and stopped.value.last_state.load_factor == 0.0


@pytest.mark.slow
def test_a_tangent_measured_at_a_noise_sized_delta_is_repaired_by_the_secant_updates(small_spec, rev_cache):
    """delta = 1e-9: the first (forward) tangent is relaxation noise (the non-smooth part of dP is 10-15 % at
    1e-6 and grows below); Broyden's updates from the iterates replace it, and the rough platen still reaches
    2 % past its peak, at about the runs of delta = 1e-4 (tolerances.NOISY_DELTA_RUNS)."""
    stepping = Stepping(n_steps=10, min_increment=1 / 160, target_dF=2.5e-3)
    result, runs = _solve(small_spec, rev_cache, ROUGH, stepping, "secant", max_increment=2e-2, delta=1e-9)
    assert result.state.load_factor == 1.0 and _finite(result)
    assert runs < NOISY_DELTA_RUNS, runs


@pytest.mark.slow
def test_companion_the_forward_tangent_at_a_noise_sized_delta_pays_seven_times_the_runs(small_spec, rev_cache):
    """The forward tangent measured at every iterate with delta = 1e-9 gets there too, at far more REV runs."""
    stepping = Stepping(n_steps=10, min_increment=1 / 160, target_dF=2.5e-3)
    result, runs = _solve(small_spec, rev_cache, ROUGH, stepping, "forward", max_increment=2e-2, delta=1e-9)
    assert result.state.load_factor == 1.0
    assert runs > FORWARD_NOISY_DELTA_RUNS, runs


@pytest.fixture(scope="module")
def undrained_shipped(small_spec, rev_cache):
    """The undrained element to 3 % with the shipped settings: (result, REV runs), once for its two tests."""
    stepping = Stepping(n_steps=10, min_increment=1 / 80, target_dF=2.5e-3)
    return _solve(small_spec, rev_cache, ROUGH, stepping, "secant", strain=0.03, case=_undrained)


def test_a_dense_sample_sheared_undrained_dilates_strongly_and_completes(small_spec, undrained_shipped):
    """At constant area the dense sample's dilatancy raises the mean stress far above sigma0 (the undrained
    case's (p', q) path climbing its line): the stiffening REVs must not stall Newton."""
    result, runs = undrained_shipped
    assert result.state.load_factor == 1.0 and _finite(result)
    mean = [-np.trace(f.cauchy.mean(axis=0)) / 2 / small_spec.sigma0 for f in result.fields]
    assert mean[-1] > 1.5, mean  # p' / sigma0 at 3 %: strong dilatancy
    areas = [np.linalg.det(f.F).mean() for f in result.fields]
    assert max(abs(a - 1.0) for a in areas) < 1e-6, areas
    assert runs < UNDRAINED_RUNS, runs


def test_an_absurd_increment_is_refused_before_any_rev_run(small_spec, rev_cache):
    """An iterate asking a Gauss point for |dF| = 0.3 (a diverging Newton direction): the material raises
    MaterialFailure (the solver then shortens or cuts) and no REV runs it, no NaN comes back."""
    with DemMaterial(small_spec, 4, DemSettings(tangent="secant"), pool="inprocess", cache_dir=rev_cache) as material:
        F = np.repeat(np.eye(2)[None], 4, axis=0)
        F[2] += np.array([[0.0, 0.3], [0.0, -0.3]])
        with pytest.raises(MaterialFailure, match="max_increment"):
            material.evaluate(F, tangent=False)
        assert material.stats.total.runs == 0
        P, _ = material.evaluate(np.repeat(np.eye(2)[None], 4, axis=0), tangent=False)  # still usable
        assert np.all(np.isfinite(P))


def test_companion_the_settings_of_before_cost_no_less_undrained(small_spec, rev_cache, undrained_shipped):
    """The same undrained element with the forward tangent, the du . r line search, stall after 2 iterates and
    no trust region: it completes too, at no fewer REV runs than the shipped settings in the same session (a
    ratio, not a count: tolerances.BEFORE_UNDRAINED_RATIO)."""
    stepping = Stepping(n_steps=10, min_increment=1 / 80)
    result, runs = _solve(small_spec, rev_cache, BEFORE, stepping, "forward", strain=0.03, case=_undrained)
    assert result.state.load_factor == 1.0
    _, shipped_runs = undrained_shipped
    assert runs > BEFORE_UNDRAINED_RATIO * shipped_runs, (runs, shipped_runs)


@pytest.mark.slow
def test_companion_without_max_increment_a_rev_runs_the_absurd_increment(small_spec, rev_cache):
    """With the guard lifted the REV is asked to follow |dF| = 0.3: 3e5 loading steps for one iterate."""
    settings = DemSettings(tangent="secant", max_increment=1.0)
    with DemMaterial(small_spec, 4, settings, pool="inprocess", cache_dir=rev_cache) as material:
        F = np.repeat(np.eye(2)[None], 4, axis=0)
        F[2] += np.array([[0.0, 0.3], [0.0, -0.3]])
        material.evaluate(F, tangent=False)
        assert material.stats.total.dem_steps > 2e5
