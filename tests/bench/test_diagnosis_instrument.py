"""bench/diagnosis/instrument.py still fits fem: it patches names that exist, records every attempt and
iterate of a real solve without changing it, and its split of the next residual closes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.diagnosis.instrument import Recorder
from fem import newton as fem_newton
from fem import solver as fem_solver
from fem.boundary import Dirichlet, Pressure
from fem.discretisation import Discretisation
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve

STEPS = 3
# A follower pressure (so that the split has a load term) on a compressed block; line search and the trust
# region on, as in the shipped rough case, so that the line-search wrappers are exercised.
SETTINGS = NewtonSettings(
    residual_tolerance=1e-10, criterion="residual", max_iterations=30, line_search=True, trust_radius=0.05
)


def _problem() -> Problem:
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    conditions = (
        Dirichlet("bottom", 1),
        Dirichlet("left", 0),
        Dirichlet("top", 1, -0.06),
        Pressure("right", increment=0.2),
    )
    return Problem(mesh, NeoHookean(1.0, 2.0), conditions)


@pytest.mark.parametrize("rule", ["energy", "residual"])
def test_the_recorder_sees_every_iterate_and_its_split_closes(rule):
    settings = dataclasses.replace(SETTINGS, line_search_rule=rule)
    plain = solve(_problem(), Stepping(n_steps=STEPS), settings)
    originals = (Discretisation.evaluate, fem_solver._attempt, fem_newton.line_search)
    with Recorder() as recorder:
        recorded = solve(_problem(), Stepping(n_steps=STEPS), settings)
    assert (Discretisation.evaluate, fem_solver._attempt, fem_newton.line_search) == originals
    # Watching changes nothing.
    np.testing.assert_array_equal(recorded.state.displacement, plain.state.displacement)
    assert [r.iterations for r in recorded.history] == [r.iterations for r in plain.history]

    assert len(recorder.attempts) == STEPS
    for attempt, record in zip(recorder.attempts, recorded.history, strict=True):
        assert attempt.outcome == f"converged (iterate {record.iterations})"
        # The predictor's iterate (the committed state) and one per Newton iterate.
        assert len(attempt.iterates) == record.iterations + 1
        assert attempt.iterates[-1].residual <= SETTINGS.residual_tolerance
        assert any(it.trials for it in attempt.iterates), "no line-search trial recorded"
        for k in range(len(attempt.iterates) - 1):
            split = recorder.split(attempt, k)
            assert split["closure"] < 1e-12
            assert split["r1"] == pytest.approx(attempt.iterates[k + 1].residual, rel=1e-12)
    # The follower load enters the split: its linearisation error is second order, not zero.
    assert recorder.split(recorder.attempts[0], 0)["load"] > 0.0


def test_dropping_the_load_stiffness_moves_it_into_the_load_term():
    """Without K_load in the operator the run still converges (the pressure is small) and the split
    still closes, the load term then carrying what K_load would have predicted."""
    with Recorder() as kept:
        solve(_problem(), Stepping(n_steps=1), SETTINGS)
    with Recorder(drop_load_stiffness=True) as dropped:
        solve(_problem(), Stepping(n_steps=1), SETTINGS)
    first_kept, first_dropped = kept.split(kept.attempts[0], 0), dropped.split(dropped.attempts[0], 0)
    assert first_dropped["closure"] < 1e-12
    assert first_dropped["load"] > 10 * first_kept["load"]
