"""Selective two-scale (coupling.selective): points rest while they respond linearly, wake up when loaded
into their nonlinear range, a wrong prediction is caught by the verification and the step redone, off is the
run without it, and a run with resting points resumes bitwise."""

from __future__ import annotations

import numpy as np
import pytest

from coupling import DemMaterial, DemSettings
from coupling.errors import CouplingSettingsError
from coupling.run import material_arguments, run_two_scale
from coupling.selective import SelectiveSettings, neighbours_of
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Stepping, solve
from tests.coupling.reproduce import assert_reproduced
from tests.coupling.test_run import drained_problem

NEWTON = NewtonSettings(
    residual_tolerance=1e-3, criterion="residual", max_iterations=8, predictor="tangent", tangent_on_demand=True
)
# Small monotonic steps of 2.5e-4 axial strain to 0.3 %: small enough for a 64-disc REV to respond linearly.
LOADING = tuple(k / 12 for k in range(1, 13))
STRAIN = 0.003


def _drained(material, sigma0):
    """The upper-left quarter of a drained biaxial test on one Q8 element (4 Gauss points)."""
    return drained_problem(material, sigma0, STRAIN)


#: Selective on, a quarter of the resting points verified each step.
ENABLED = SelectiveSettings(enabled=True, verify_fraction=0.25)
SELECTIVE = DemSettings(selective=ENABLED)


def _material(spec, cache, settings=SELECTIVE):
    """A DemMaterial of 4 Gauss points in process with ``settings`` (selective on unless they say otherwise)."""
    return DemMaterial(spec, 4, settings, pool="inprocess", cache_dir=cache)


def _F(strain: float) -> np.ndarray:
    """A uniform compression (4, 2, 2): axial -strain, lateral +0.3 strain."""
    return np.tile(np.array([[1.0 + 0.3 * strain, 0.0], [0.0, 1.0 - strain]]), (4, 1, 1))


def _step(material, strain: float) -> None:
    """One material step at ``strain``: a tangent evaluation, a correction at the same F, a commit."""
    material.evaluate(_F(strain))
    material.evaluate(_F(strain), tangent=False)
    material.commit()


def test_settings_refuse_bad_values():
    for bad in ({"tolerance": 0.0}, {"tolerance": 1.5}, {"verify_fraction": 0.0}, {"enabled": "yes"}):
        with pytest.raises(CouplingSettingsError, match=next(iter(bad))):
            SelectiveSettings(**bad)


def test_neighbours_are_the_points_of_elements_sharing_a_node():
    mesh = rectangle(3.0, 1.0, 3, 1, element="Q4")  # elements 0 - 1 - 2 in a row
    neighbours = neighbours_of(mesh.elements, 4)
    assert set(neighbours[0]) == set(range(8))  # element 0 and element 1
    assert set(neighbours[5]) == set(range(12))  # the middle element touches both
    assert 0 not in neighbours[9]


def _rest(material) -> float:
    """Load in small steps until every point rests; returns the strain reached."""
    for strain in (5e-4, 1e-3, 1.5e-3, 2e-3, 2.5e-3):
        _step(material, strain)
        if not material.selective.active.any():
            return strain
    raise AssertionError("no point went to rest on small linear steps")


def test_a_point_rests_after_a_linear_step_and_wakes_when_loaded_beyond_it(small_spec, rev_cache):
    with _material(small_spec, rev_cache, DemSettings(tangent="forward", dedupe=False, selective=ENABLED)) as material:
        selective = material.selective
        _step(material, 5e-4)
        assert selective.active.all()  # the first step: nothing to forecast from
        strain = _rest(material)
        rev_F = selective.rev_F.copy()
        runs = material.stats.total.runs
        _step(material, strain + 5e-5)  # on in the same direction, within the reach
        # One of the four verified (a main run and 4 perturbations), the three others predicted without a run.
        assert material.stats.total.runs - runs == 5
        assert selective.last["verified"] == 1 and selective.last["verify_error"] < selective.settings.tolerance
        resting = selective.last["ran"] == 0
        assert resting.sum() == 3 and np.array_equal(selective.rev_F[resting], rev_F[resting])  # REVs kept
        _step(material, strain - 5e-5)  # unloading: the increment turned, every REV runs
        assert selective.last["ran"].all()
        _step(material, 3e-3)  # loaded far beyond the increments it was linear over: nonlinear, awake
        assert selective.last["ran"].all() and selective.active.all()
        # Each REV was given the whole F since it last ran, in one run: it is where the FEM's F is.
        assert np.array_equal(selective.rev_F, material.committed_F)


def test_a_wrong_prediction_is_caught_and_its_neighbours_woken(small_spec, rev_cache):
    neighbours = ((0, 1), (0, 1), (2,), (3,))
    settings = SelectiveSettings(enabled=True, neighbours=neighbours)
    with _material(small_spec, rev_cache, DemSettings(dedupe=False, selective=settings)) as material:
        selective = material.selective
        _step(material, 5e-4)
        strain = _rest(material)
        selective.sample[:] = False
        selective.sample[0] = True  # verify point 0 only
        predicted = selective.predict(_F(strain + 2e-4), material.committed_F)
        selective.tangent[:2] *= 10.0  # a planted wrong tangent at points 0 and 1
        runs = material.stats.total.runs
        P, _ = material.evaluate(_F(strain + 2e-4), tangent=False)
        assert selective.redone == 1 and selective.woken.tolist() == [True, True, False, False]  # and its neighbour
        assert material.stats.total.runs - runs == 2  # the woken two ran (point 0 once), the others rest
        wrong = selective.predict(_F(strain + 2e-4), material.committed_F)
        for g in (0, 1):  # the REV's answer reached the solver, not the wrong prediction
            assert np.abs(P[g] - wrong[g]).max() > selective.settings.tolerance * np.abs(P[g]).max()
        assert np.array_equal(P[2:], predicted[2:])  # the others: their (right) predictions
        material.commit()
        assert selective.last["ran"].tolist() == [1, 1, 0, 0]
        assert selective.last["verify_error"] > selective.settings.tolerance


def test_a_wrong_tangent_is_caught_within_the_solve(small_spec, rev_cache):
    planted = []

    def plant(record, fields):
        selective = material.selective
        if not planted and not selective.active.any():  # the first step after which every point rests
            selective.tangent *= 3.0
            selective.sample[:] = True
            planted.append((record.step, selective.redone))
        elif len(planted) == 1:
            planted.append((record.step, selective.redone, selective.last["ran"].copy()))

    with _material(small_spec, rev_cache) as material:
        solve(
            _drained(material, small_spec.sigma0),
            Stepping(load_factors=LOADING, min_increment=1e-3),
            NEWTON,
            on_step=plant,
        )
    assert len(planted) == 2, "no step put the points to rest"
    (step, redone), (next_step, redone_after, ran) = planted
    assert next_step == step + 1 and redone_after > redone  # the step's iterate evaluated again, woken
    assert ran.all()  # every REV ran in it (one element: every point a neighbour)


def _run(spec, cache, out, stepping, selective, **arguments):
    settings = DemSettings(selective=selective)
    with DemMaterial(spec, 4, settings, pool="inprocess", cache_dir=cache, **arguments) as material:
        return run_two_scale(
            _drained(material, spec.sigma0),
            stepping,
            NEWTON,
            out,
            checkpoint_every=2,
            resume="states" in arguments,
            config={"case": "selective"},
        ).data


def test_off_is_the_run_without_it(small_spec, rev_cache, tmp_path):
    stepping = Stepping(load_factors=LOADING[:3])
    without = _run(small_spec, rev_cache, tmp_path / "without", stepping, None)
    off = _run(small_spec, rev_cache, tmp_path / "off", stepping, SelectiveSettings(enabled=False))
    assert sorted(off.history) == sorted(without.history) and sorted(off.fields) == sorted(without.fields)
    for name in without.history:
        if name not in ("wall_time", "yade_time", "switch_time"):
            assert np.array_equal(np.stack(off.history[name]), np.stack(without.history[name]), equal_nan=True), name
    for name in without.fields:
        assert np.array_equal(off.field(name), without.field(name), equal_nan=True), name


@pytest.mark.slow  # selective is off by default; its fast tests stay
def test_a_run_with_resting_points_resumes_bitwise(small_spec, rev_cache, tmp_path):
    settings = SelectiveSettings(enabled=True)
    full = _run(small_spec, rev_cache, tmp_path / "full", Stepping(load_factors=LOADING), settings)
    assert full.field("active").shape == (full.n_records, 4)
    resting = np.flatnonzero(full.column("active_points")[1:-1] < 4) + 1  # steps after which points rest
    assert len(resting), "no point rested"
    part = tmp_path / "part"
    first = _run(small_spec, rev_cache, part, Stepping(load_factors=LOADING[: resting[0]]), settings)
    assert first.column("active_points")[-1] < 4  # the checkpoint holds resting points
    resumed = _run(
        small_spec, rev_cache, part, Stepping(load_factors=LOADING), settings, **material_arguments(part / "run.h5")
    )
    # Bitwise up to YADE's rare round-off alternative in a long-lived process (tests/coupling/reproduce.py):
    # the stresses and the verified errors derived from them; the counts, which decide the run, exactly.
    for name in ("u", "F", "P", "active"):
        assert_reproduced(name, resumed.field(name), full.field(name))
    assert_reproduced("verify_error", resumed.column("verify_error"), full.column("verify_error"))
    for name in ("active_points", "verified_points", "rev_runs"):
        assert np.array_equal(resumed.column(name), full.column(name)), name
