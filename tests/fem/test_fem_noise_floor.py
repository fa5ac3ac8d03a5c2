"""Newton on a material whose stress jumps on a grid finer than Newton's corrections (like a DEM REV's):
it stalls above the tolerance, keeps its best iterate at the noise floor (acceptable_residual, and
floor_acceptance on a step's last attempt), cuts at once when it stalls above that, and grows no step after."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem.boundary import Dirichlet
from fem.errors import ConvergenceError
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve


class _Noisy(NeoHookean):
    """NeoHookean plus a stress 'noise' that jumps on a 1e-7 grid of F (like a DEM REV's), and an exact
    tangent of the smooth part only: Newton cannot reduce the residual below the noise."""

    amplitude = 2e-4

    def evaluate(self, F, tangent=True):
        P, A = super().evaluate(F, tangent)
        phase = np.floor(F.sum(axis=(1, 2)) / 1e-7)
        return P + self.amplitude * np.cos(7.0 * phase)[:, None, None] * np.eye(2), A


def _noisy_problem():
    mesh = rectangle(1.0, 1.0, 2, 2, element="Q8")
    conditions = (Dirichlet("left", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.05))
    return Problem(mesh, _Noisy(mu=1.0, lam=2.0), conditions)


def test_a_noisy_material_stalls_above_the_tolerance_and_fails():
    settings = NewtonSettings(residual_tolerance=1e-4, criterion="residual", max_iterations=8)
    with pytest.raises(ConvergenceError, match="no convergence in 8 iterations"):
        solve(_noisy_problem(), Stepping(n_steps=1, min_increment=1.0), settings)


def test_acceptable_residual_accepts_the_best_iterate_at_the_noise_floor():
    settings = NewtonSettings(
        residual_tolerance=1e-4, criterion="residual", max_iterations=8, acceptable_residual=1e-2, stall_iterations=2
    )
    problem = _noisy_problem()
    result = solve(problem, Stepping(n_steps=1, min_increment=1.0), settings)
    (record,) = result.history
    assert record.noise_floor and 1e-4 < min(record.residuals) <= 1e-2
    # The accepted iterate is the best one, and its stress is the one reported.
    assert record.residuals[-1] == min(record.residuals) and record.iterations == len(record.residuals) - 1
    P, _ = problem.material.evaluate(result.fields[-1].F, tangent=False)
    np.testing.assert_array_equal(result.fields[-1].P, P)
    # It stopped early (stall_iterations after the best) rather than spending max_iterations.
    assert record.evaluations < 8
    # A well-behaved step is unaffected by the setting.
    smooth = Problem(problem.mesh, NeoHookean(mu=1.0, lam=2.0), problem.conditions)
    assert not solve(smooth, Stepping(n_steps=1), settings).history[0].noise_floor


def test_a_step_accepted_at_the_noise_floor_does_not_grow_the_increment():
    """Growth follows easy converged steps only: two load steps of the noisy material, the first accepted
    at the floor after few iterates, keep their increment; the smooth material's easy steps grow it."""
    settings = NewtonSettings(
        residual_tolerance=1e-4, criterion="residual", max_iterations=8, acceptable_residual=1e-2, stall_iterations=2
    )
    stepping = Stepping(load_factors=(0.25, 1.0), max_increment=1.0, easy_iterations=8, min_increment=0.01)
    noisy = solve(_noisy_problem(), stepping, settings)
    floors = [r for r in noisy.history if r.noise_floor]
    assert floors and all(r.iterations <= stepping.easy_iterations for r in floors)
    increments = [r.increment for r in noisy.history]
    for record, following in zip(noisy.history, increments[1:], strict=False):
        if record.noise_floor:
            assert following <= record.increment * (1 + 1e-12), increments
    problem = _noisy_problem()
    smooth = solve(Problem(problem.mesh, NeoHookean(mu=1.0, lam=2.0), problem.conditions), stepping, settings)
    assert smooth.history[1].increment > smooth.history[0].increment


def test_acceptable_residual_is_validated():
    with pytest.raises(ValueError, match="acceptable_residual must be None or finite and >= residual_tolerance"):
        NewtonSettings(residual_tolerance=1e-3, acceptable_residual=1e-4)
    with pytest.raises(ValueError, match="stall_iterations must be an integer >= 1"):
        NewtonSettings(stall_iterations=0)


class _Crawling(_Noisy):
    """The noisy material with a larger noise: its floor (about 4e-3) lies above acceptable_residual."""

    amplitude = 5e-2


def test_a_stall_above_acceptable_residual_cuts_at_once():
    """The early cut: an attempt that stalls above acceptable_residual fails after stall_iterations
    iterates without progress, not after max_iterations (companion: the same attempt with
    acceptable_residual None, i.e. without the stall rule, spends all max_iterations)."""
    mesh = _noisy_problem().mesh
    problem = Problem(mesh, _Crawling(mu=1.0, lam=2.0), _noisy_problem().conditions)
    common = dict(residual_tolerance=1e-6, criterion="residual", max_iterations=30)
    early = NewtonSettings(**common, acceptable_residual=1e-5, stall_iterations=2)
    with pytest.raises(ConvergenceError, match="no 10% progress") as caught:
        solve(problem, Stepping(n_steps=1, min_increment=1.0), early)
    assert "no convergence" not in str(caught.value)
    with pytest.raises(ConvergenceError, match="no convergence in 30 iterations"):
        solve(problem, Stepping(n_steps=1, min_increment=1.0), NewtonSettings(**common))


class _NoisyWithFloor(_Noisy):
    """The noisy material, saying how noisy it is (stress_noise): the floor floor_acceptance reads."""

    def stress_noise(self):
        return np.full((16, 2, 2), self.amplitude)  # 2 x 2 Q8, 4 Gauss points each


def test_floor_acceptance_keeps_a_stalled_best_only_on_the_last_attempt_a_step_may_make():
    """Cut first: the attempts that may still be cut are cut (1 -> 0.5 -> 0.25); the last one (a cut would
    be below min_increment) keeps its best iterate within floor_acceptance x its floor. Companion: without
    floor_acceptance the same run stops."""
    settings = NewtonSettings(
        residual_tolerance=1e-6, criterion="residual", max_iterations=8, acceptable_residual=1e-6, stall_iterations=2
    )
    stepping = Stepping(n_steps=1, min_increment=0.25, cut_factor=0.5)
    mesh = rectangle(1.0, 1.0, 2, 2, element="Q8")
    conditions = (Dirichlet("left", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.05))
    problem = Problem(mesh, _NoisyWithFloor(mu=1.0, lam=2.0), conditions)
    with pytest.raises(ConvergenceError, match="min_increment"):
        solve(problem, stepping, settings)
    lenient = dataclasses.replace(settings, floor_acceptance=10.0)
    result = solve(problem, stepping, lenient)
    assert result.state.load_factor == 1.0
    first = result.history[0]
    assert first.cuts == 2 and first.increment == pytest.approx(0.25) and first.noise_floor
    assert all(r.noise_floor and r.residuals[-1] <= 10.0 * r.floor for r in result.history)
