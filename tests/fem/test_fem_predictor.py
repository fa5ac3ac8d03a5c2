"""The "nearer" predictor: each step starts from whichever of the tangent predictor and the extrapolation came
nearer the last step's converged state (fem.predictor)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import rough_compression

from fem.materials import NeoHookean
from fem.predictor import Starts
from fem.solver import NewtonSettings, SolverState, Stepping, solve

SETTINGS = dict(criterion="residual", max_iterations=40)
# Easy for the stale tangent's linear contraction: every step may be followed by the extrapolation.
STEPPING = Stepping(n_steps=6, easy_iterations=10)


class StaleTangent(NeoHookean):
    """A neo-Hookean solid whose tangent is always its reference one: like a held DEM tangent gone stale, the
    tangent predictor misses the response, while the path it follows is smooth."""

    def evaluate(self, F, tangent=True):
        P, A = super().evaluate(F, tangent)
        if tangent:
            reference = np.broadcast_to(np.eye(2), F.shape).copy()
            A = super().evaluate(reference, True)[1]
        return P, A


def _solve(material, predictor: str, start: SolverState | None = None, tolerance: float = 1e-6):
    states = []
    settings = NewtonSettings(predictor=predictor, **dict(SETTINGS, residual_tolerance=tolerance))
    result = solve(
        rough_compression(material, 0.1), STEPPING, settings, start=start,
        on_step=lambda record, fields: states.append(fields.state),
    )  # fmt: skip
    return result, states


def test_the_extrapolation_leads_where_it_came_nearer_the_converged_state():
    converged, free = np.array([1.0, 2.0, 5.0]), np.array([0, 1])
    nearer = Starts(extrapolated=np.array([1.0, 2.1, 0.0]), tangent=np.array([1.2, 2.0, 5.0]))
    assert nearer.extrapolation_leads(converged, free, otherwise=False)  # the fixed entry does not count
    farther = Starts(extrapolated=np.array([1.3, 2.0, 5.0]), tangent=nearer.tangent)
    assert not farther.extrapolation_leads(converged, free, otherwise=True)
    for one_made in (Starts(tangent=nearer.tangent), Starts(extrapolated=nearer.extrapolated)):
        assert one_made.extrapolation_leads(converged, free, otherwise=True)  # no judgement: as before


def test_with_a_right_tangent_every_step_starts_from_the_tangent_predictor():
    """With its exact tangent the tangent predictor is nearer at every step: the run is the tangent's, bit for
    bit, although the extrapolation is made (and measured) at every step after the first."""
    nearer, states = _solve(NeoHookean(1.0, 2.0), "nearer")
    tangent, _ = _solve(NeoHookean(1.0, 2.0), "tangent")
    assert [r.residuals for r in nearer.history] == [r.residuals for r in tangent.history]
    np.testing.assert_array_equal(nearer.state.displacement, tangent.state.displacement)
    assert not any(state.extrapolation_leads for state in states)


def test_with_a_stale_tangent_the_steps_start_from_the_extrapolation():
    """The stale tangent's predictor lands farther than the extrapolation from the second step on: from the
    third, the steps start from the extrapolation, and take fewer corrections than the tangent's."""
    nearer, states = _solve(StaleTangent(1.0, 2.0), "nearer")
    tangent, _ = _solve(StaleTangent(1.0, 2.0), "tangent")
    assert [state.extrapolation_leads for state in states] == [False] + [True] * 5
    assert [r.residuals for r in nearer.history[:2]] == [r.residuals for r in tangent.history[:2]]
    later = slice(2, None)
    assert sum(r.iterations for r in nearer.history[later]) < sum(r.iterations for r in tangent.history[later])
    # The tangent predictor made beside an extrapolated start costs one evaluation, at the committed state.
    assert all(r.evaluations == r.iterations + 2 for r in nearer.history[later])


@pytest.mark.parametrize("resume_after", [1, 3])
def test_nearer_restart_is_bitwise_identical(resume_after):
    full, states = _solve(StaleTangent(1.0, 2.0), "nearer")
    checkpoint = SolverState.from_arrays(states[resume_after - 1].to_arrays())
    resumed, _ = _solve(StaleTangent(1.0, 2.0), "nearer", start=checkpoint)
    np.testing.assert_array_equal(resumed.state.displacement, full.state.displacement)
    assert [r.residuals for r in resumed.history] == [r.residuals for r in full.history[resume_after:]]


def test_an_extrapolated_start_is_corrected_once_before_it_is_accepted():
    """From a state whose next step starts from the extrapolation, at a tolerance loose enough for its start:
    the plain extrapolation accepts that start as it is, with the last step's imbalance in it; "nearer"
    evaluates the same start, then corrects it once with the tangent predictor's solve."""
    _, states = _solve(StaleTangent(1.0, 2.0), "extrapolate", tolerance=1e-2)
    leading = dataclasses.replace(states[1], extrapolation_leads=True)
    assert leading.previous_increment  # the second step was easy: there is a path to extrapolate along
    runs = {
        predictor: solve(
            rough_compression(StaleTangent(1.0, 2.0), 0.1), STEPPING,
            NewtonSettings(predictor=predictor, **dict(SETTINGS, residual_tolerance=1e-2)), start=leading.copy(),
        ).history[0]
        for predictor in ("extrapolate", "nearer")
    }  # fmt: skip
    assert runs["extrapolate"].iterations == 0
    assert runs["nearer"].residuals[0] == runs["extrapolate"].residuals[0]  # the same start
    assert runs["nearer"].iterations >= 1
