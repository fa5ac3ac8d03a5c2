"""fem.observer: a solve tells its observer every attempt, iterate, linear solve, line-search trial and cut,
in order, and watching changes nothing (bitwise)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem.boundary import Dirichlet, Pressure
from fem.iterates import Outcome
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.observer import (
    AttemptEnded,
    AttemptStarted,
    Cut,
    IterateEvaluated,
    LinearSolve,
    LineSearchTrial,
    Recording,
    StepLength,
)
from fem.solver import NewtonSettings, Problem, Stepping, solve
from tests.fem.helpers import Collapsing

STEPS = 3
# A follower pressure on a compressed block; line search and the trust region on, so that trials happen.
SETTINGS = NewtonSettings(
    residual_tolerance=1e-10, criterion="residual", max_iterations=30, line_search=True, trust_radius=0.05
)


def _problem(strain: float = 0.06) -> Problem:
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    conditions = (
        Dirichlet("bottom", 1),
        Dirichlet("left", 0),
        Dirichlet("top", 1, -strain),
        Pressure("right", increment=0.2),
    )
    return Problem(mesh, NeoHookean(1.0, 2.0), conditions)


def _same(watched, plain) -> None:
    np.testing.assert_array_equal(watched.state.displacement, plain.state.displacement)
    assert [r.residuals for r in watched.history] == [r.residuals for r in plain.history]
    for a, b in zip(watched.fields, plain.fields, strict=True):
        np.testing.assert_array_equal(a.P, b.P)


@pytest.mark.parametrize("rule", ["energy", "residual"])
@pytest.mark.parametrize("predictor", ["tangent", "dirichlet"])
def test_every_attempt_and_iterate_is_seen_in_order_and_watching_changes_nothing(rule, predictor):
    settings = dataclasses.replace(SETTINGS, line_search_rule=rule, predictor=predictor)
    plain = solve(_problem(), Stepping(n_steps=STEPS), settings)
    recording = Recording()
    watched = solve(_problem(), Stepping(n_steps=STEPS), settings, observer=recording)
    _same(watched, plain)

    attempts = recording.attempts()
    assert len(attempts) == STEPS and not recording.of(Cut)
    for events, record in zip(attempts, watched.history, strict=True):
        started, ended = events[0], events[-1]
        assert isinstance(started, AttemptStarted) and started.kind == "first" and started.step == record.step
        assert started.lam == record.load_factor
        assert isinstance(ended, AttemptEnded) and ended.succeeded and ended.outcome is Outcome.CONVERGED
        assert ended.iterations == record.iterations and ended.wall_time > 0
        iterates = [e for e in events if isinstance(e, IterateEvaluated)]
        # The predictor's (or the committed state's) and one per Newton iterate, numbered in order.
        assert [e.k for e in iterates] == list(range(record.iterations + 1))
        assert iterates[0].predictor == (predictor == "tangent")
        assert [e.residual for e in iterates] == record.residuals
        assert iterates[-1].residual <= SETTINGS.residual_tolerance
        assert iterates[-1].linearisation.evaluation.P.shape == (watched.fields[0].P.shape[0], 2, 2)
        # Each iterate a linear solve (the energy test needs the correction), then, but for the converged
        # one, its step (the line-search trials in between).
        solves = [e for e in events if isinstance(e, LinearSolve)]
        steps = [e for e in events if isinstance(e, StepLength)]
        assert [e.k for e in solves] == list(range(record.iterations + 1))
        assert [e.k for e in steps] == list(range(record.iterations))
        for event in solves:
            assert event.correction.shape == event.iterate.x.shape
        order = [type(e).__name__ for e in events if not isinstance(e, LineSearchTrial)]
        expected = ["IterateEvaluated", "LinearSolve", "StepLength"] * record.iterations
        expected += ["IterateEvaluated", "LinearSolve"]
        assert order == ["AttemptStarted", *expected, "AttemptEnded"]
    trials = recording.of(LineSearchTrial)
    assert trials, "no line-search trial recorded"
    assert all(0 < t.s <= 1 and np.isfinite(t.value) and t.residual >= 0 for t in trials)


def test_a_failed_attempt_ends_failed_and_its_cut_is_seen():
    """One step of 40 % with few iterations allowed fails and is cut: the observer sees the failure, the cut
    and the attempt after it, and the solve is the one it is unwatched."""
    settings = NewtonSettings(residual_tolerance=1e-10, criterion="residual", max_iterations=3, predictor="dirichlet")
    stepping = Stepping(n_steps=1, min_increment=1e-3)
    plain = solve(_problem(0.4), stepping, settings)
    recording = Recording()
    watched = solve(_problem(0.4), stepping, settings, observer=recording)
    _same(watched, plain)

    cuts = recording.of(Cut)
    assert len(cuts) == sum(r.cuts for r in watched.history) >= 1
    failed = [e for e in recording.of(AttemptEnded) if not e.succeeded]
    assert len(failed) == len(cuts) and all(e.message and e.iterations is None for e in failed)
    first = cuts[0]
    assert first.action == "cut" and first.next_increment == pytest.approx(0.5 * first.increment)
    starts, ends = recording.of(AttemptStarted), recording.of(AttemptEnded)
    # Every attempt is closed before the next one starts.
    kinds = [type(e) for e in recording.events if isinstance(e, AttemptStarted | AttemptEnded)]
    assert kinds == [AttemptStarted, AttemptEnded] * len(starts)
    # After a failure comes a cut attempt, by the increment its Cut said; after a success the next step's first.
    assert starts[0].kind == "first"
    for before, start in zip(ends, starts[1:], strict=False):
        assert start.kind == ("first" if before.succeeded else "cut")
    after_cuts = [abs(start.increment) for before, start in zip(ends, starts[1:], strict=False) if not before.succeeded]
    assert after_cuts == pytest.approx([cut.next_increment for cut in cuts])


def test_a_stabilised_attempt_is_seen_after_the_failure_it_remedies():
    """A column whose top element collapses after step 1: step 2's only attempt fails (singular), the
    observer sees a Cut "stabilised", then the stabilised attempt, which converges."""
    mesh = rectangle(1.0, 2.0, 1, 2, element="Q4")
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.04))
    settings = NewtonSettings(residual_tolerance=1e-9, criterion="residual", max_iterations=10, stabilisation=1e-3)
    stepping = Stepping(n_steps=2, min_increment=0.5)
    plain = solve(Problem(mesh, Collapsing(np.arange(4, 8)), conditions), stepping, settings)
    recording = Recording()
    watched = solve(Problem(mesh, Collapsing(np.arange(4, 8)), conditions), stepping, settings, observer=recording)
    _same(watched, plain)
    assert [(c.step, c.action) for c in recording.of(Cut)] == [(2, "stabilised")]
    assert [(s.step, s.kind) for s in recording.of(AttemptStarted)] == [(1, "first"), (2, "first"), (2, "stabilised")]
    assert [e.succeeded for e in recording.of(AttemptEnded)] == [True, False, True]
    assert "singular" in recording.of(AttemptEnded)[1].message
