"""A material that settles its committed states on request (fem.protocol.settle_committed): after a step's first
failed attempt the solver asks it once, and tries the same increment again from the settled state before it
cuts. The column's top element collapses once the first step is committed (as a DEM REV past its peak): no
stiffness, so the next step fails; settled, its Gauss points carry a tenth of the elastic response (the
collapse done at rest), and the step converges to the tolerance, its residual the true one."""

from __future__ import annotations

import numpy as np
import pytest

from fem.boundary import Dirichlet
from fem.errors import ConvergenceError
from fem.mesh import rectangle
from fem.observer import Cut, Observer
from fem.solver import NewtonSettings, Problem, Stepping, solve
from tests.fem.helpers import Collapsing


class Settling(Collapsing):
    """Collapsing, whose dead points carry a tenth of the elastic response once settled; it settles once a
    step, when it has dead points (none before the first commit)."""

    def __init__(self, dead: np.ndarray):
        super().__init__(dead)
        self.settled, self.asked, self._asked_this_step = False, 0, False

    def evaluate(self, F, tangent=True):
        if not self.settled:
            return super().evaluate(F, tangent)
        P, A = self.elastic.evaluate(F, tangent)
        P[self.dead] *= 0.1
        if A is not None:
            A[self.dead] *= 0.1
        return P, A

    def settle_committed(self) -> bool:
        self.asked += 1
        if self.commits == 0 or self.settled or self._asked_this_step:
            return False
        self.settled = self._asked_this_step = True
        return True

    def commit(self):
        super().commit()
        self._asked_this_step = False


class Actions(Observer):
    def __init__(self):
        self.actions: list[str] = []

    def notify(self, event) -> None:
        if isinstance(event, Cut):
            self.actions.append(event.action)


def _column(material):
    mesh = rectangle(1.0, 2.0, 1, 2, element="Q4")
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.04))
    return Problem(mesh, material, conditions)


SETTINGS = NewtonSettings(residual_tolerance=1e-9, criterion="residual", max_iterations=10)
STEPPING = Stepping(n_steps=2, min_increment=0.5)


def test_without_settling_the_collapsed_column_stops_the_run():
    with pytest.raises(ConvergenceError, match=r"step 2 "):
        solve(_column(Collapsing(np.arange(4, 8))), STEPPING, SETTINGS)


def test_a_failed_attempt_settles_the_material_once_and_the_same_increment_converges():
    material, actions = Settling(np.arange(4, 8)), Actions()
    result = solve(_column(material), STEPPING, SETTINGS, observer=actions)
    first, second = result.history
    assert actions.actions == ["settled"] and material.settled
    assert first.cuts == second.cuts == 0 and second.load_factor == 1.0  # a settled retry is no cut
    assert second.residual <= 1e-9 and second.stabilising == 0.0  # the true equilibrium, no springs


def test_a_material_that_has_nothing_to_settle_is_cut_as_before():
    """settle_committed answering False: the step is cut as without it (here no cut is left: the run stops)."""

    class Nothing(Collapsing):
        def settle_committed(self) -> bool:
            return False

    with pytest.raises(ConvergenceError, match=r"step 2 "):
        solve(_column(Nothing(np.arange(4, 8))), STEPPING, SETTINGS)
