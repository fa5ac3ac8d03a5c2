"""The stabilised last attempt (NewtonSettings.stabilisation) on a material that collapses at a fixed F: the
top element of a column loses its stress and its stiffness once the first step is committed (as a DEM REV
that collapses past its peak), so the DOFs only it holds have no stiffness and no cut balances the next
step. Without stabilisation the run stops; with it the step converges, and the imbalance it leaves is the
springs' force, recorded."""

from __future__ import annotations

import numpy as np
import pytest

from fem.boundary import Dirichlet
from fem.discretisation import Discretisation
from fem.errors import ConvergenceError
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve
from tests.fem.helpers import Collapsing


def _column():
    """A 1 x 2 column of Q4 elements, fixed at its base and compressed from its top; the top element
    (Gauss points 4-7) collapses after the first step, leaving the top corners' x DOFs with no stiffness."""
    mesh = rectangle(1.0, 2.0, 1, 2, element="Q4")
    top = np.arange(4, 8)
    assert np.all(mesh.nodes[mesh.elements[1], 1] >= 1.0), "element 1 is the top one"
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.04))
    return Problem(mesh, Collapsing(top), conditions)


SETTINGS = dict(residual_tolerance=1e-9, criterion="residual", max_iterations=10)
STEPPING = Stepping(n_steps=2, min_increment=0.5)


def test_without_stabilisation_the_step_after_the_collapse_stops_the_run():
    with pytest.raises(ConvergenceError, match=r"step 2 .*singular tangent"):
        solve(_column(), STEPPING, NewtonSettings(**SETTINGS))


def test_the_stabilised_attempt_converges_and_records_the_imbalance_it_leaves():
    problem = _column()
    result = solve(problem, STEPPING, NewtonSettings(**SETTINGS, stabilisation=0.1))
    first, second = result.history
    # The first step did not fail: it was not stabilised.
    assert first.stabilising == 0.0 and first.stabilising_work == 0.0 and first.work > 0
    assert second.stabilising > 0.0 and second.residuals[-1] <= 1e-9
    # What is recorded is the imbalance of the saved state without the springs, measured independently.
    disc = Discretisation(problem)
    state = result.state
    unbalanced = disc.residual(state.displacement.reshape(-1), state.multipliers, state.load_factor, False)
    assert unbalanced.residual == pytest.approx(second.stabilising, rel=1e-6)
    # The step's residual is that true imbalance, not the converged residual with the springs.
    assert second.residual == pytest.approx(unbalanced.residual, rel=1e-9) and second.residual > 1e-3
    assert first.residual == first.residuals[-1]
    # The springs did work: they held the column's middle nodes away from where the base alone puts them.
    assert second.stabilising_work > 0.0


def test_stabilisation_is_validated():
    with pytest.raises(ValueError, match="stabilisation must be None or finite and > 0"):
        NewtonSettings(stabilisation=0.0)


def test_a_run_whose_last_attempts_never_fail_is_the_same_with_stabilisation_bit_for_bit():
    """Inert until a last attempt fails: a NeoHookean column compressed in steps small enough to be last
    ones (min_increment = the step) gives the same displacements, residuals and records with it."""
    mesh = rectangle(1.0, 2.0, 1, 2, element="Q4")
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.1))
    problem = Problem(mesh, NeoHookean(mu=1.0, lam=2.0), conditions)
    stepping = Stepping(n_steps=4, min_increment=0.25)
    plain = solve(problem, stepping, NewtonSettings(**SETTINGS))
    stabilised = solve(problem, stepping, NewtonSettings(**SETTINGS, stabilisation=0.1))
    np.testing.assert_array_equal(plain.state.displacement, stabilised.state.displacement)
    for a, b in zip(plain.history, stabilised.history, strict=True):
        assert a.residuals == b.residuals and a.work == b.work and b.stabilising == 0.0
