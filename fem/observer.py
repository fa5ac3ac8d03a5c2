"""Watching a solve: the typed events ``fem.solver.solve`` and ``fem.newton.newton`` pass to an observer.

``solve(..., observer=obs)`` calls ``obs.notify(event)`` at each place a solve decides something: an
attempt of a step starts (``AttemptStarted``) and ends (``AttemptEnded``, with its outcome); each iterate
is evaluated (``IterateEvaluated``: the predictor's, then Newton's, numbered k from 0 within the attempt,
so an attempt of n iterations has n + 1 of them); each linear solve (``LinearSolve``); each line-search
trial (``LineSearchTrial``); each step length taken (``StepLength``); and a failed attempt's remedy
(``Cut``: a smaller increment, the same one with the material's fresh tangent, or stabilised).

Watching changes nothing: the events hold what the solver already has (its arrays, not copies: an
observer that keeps one past the event copies it) and the solve does not look at what the observer does,
unless it raises, which ends the solve with that exception.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy import ndarray

from .iterates import Iterate, Linearisation, Outcome

__all__ = [
    "NULL_OBSERVER",
    "AttemptEnded",
    "AttemptStarted",
    "Cut",
    "Event",
    "IterateEvaluated",
    "LineSearchTrial",
    "LinearSolve",
    "NullObserver",
    "Observer",
    "Recording",
    "StepLength",
]

#: What started an attempt: the step's first, or the remedy of the attempt before it (``Cut.action``).
ATTEMPT_KINDS = ("first", "cut", "settled", "fresh tangent", "stabilised")


@dataclass(frozen=True)
class AttemptStarted:
    """An attempt of step ``step`` (counted from 1) towards load factor ``lam`` by ``increment``, from the
    converged displacement ``committed`` (n_nodes, 2); ``kind``: one of ATTEMPT_KINDS."""

    step: int
    lam: float
    increment: float
    committed: ndarray
    kind: str


@dataclass(frozen=True)
class AttemptEnded:
    """The attempt's end: ``outcome`` (CONVERGED, MEASURED_FLOOR or ACCEPTED_AT_FLOOR when it succeeded;
    what Newton's test said of a failure, or None for an unusable iterate), the iterations of the iterate
    taken (None for a failure), the failure's message ("" for a success) and the attempt's wall time (s)."""

    step: int
    lam: float
    succeeded: bool
    outcome: Outcome | None
    iterations: int | None
    message: str
    wall_time: float


@dataclass(frozen=True)
class IterateEvaluated:
    """Iterate k of the attempt, just evaluated (``predictor``: the tangent predictor's, the converged state
    at the new load factor). ``iterate`` is Newton's (x (n_free,), r, residual, floor, data)."""

    k: int
    iterate: Iterate
    predictor: bool = False

    @property
    def residual(self) -> float:
        return self.iterate.residual

    @property
    def linearisation(self) -> Linearisation | None:
        """The discretisation's data of the iterate (u, the material's F, P, A), None for another system's."""
        data = self.iterate.data
        return data if isinstance(data, Linearisation) else None


@dataclass(frozen=True)
class LinearSolve:
    """The linear solve at iterate k: the ``operator`` factorised (n_dofs, n_dofs; the follower loads' and a
    stabilised attempt's springs included), the ``correction`` of the free DOFs (n_free,), the new total
    ``multipliers`` (n_c,), and the ``iterate`` (whose data holds the tangent asked on demand)."""

    k: int
    operator: Any
    correction: ndarray
    multipliers: ndarray
    iterate: Iterate


@dataclass(frozen=True)
class LineSearchTrial:
    """A line-search trial from iterate k at step length ``s``: ``value`` the rule's measure over its value at
    s = 0 (g(s) / g(0), g = dx . r, for the energy rule; the relative residual's ratio for the residual rule),
    ``residual`` the trial's relative residual; both NaN for a trial the material refused."""

    k: int
    s: float
    value: float
    residual: float


@dataclass(frozen=True)
class StepLength:
    """The step taken from iterate k: its length s along the correction (the trust region's and the line
    search's; 1 for a full Newton step) and the norm of the step, s |dx|."""

    k: int
    step_length: float
    norm: float


@dataclass(frozen=True)
class Cut:
    """A failed attempt of step ``step`` to ``lam`` by ``increment``, and what follows: ``action`` "cut" (the
    next attempt by ``next_increment``), "settled", "fresh tangent" or "stabilised" (the same increment again);
    ``reason`` the failure's message. The attempt after which the run stops has none."""

    step: int
    lam: float
    increment: float
    action: str
    next_increment: float
    reason: str


Event = AttemptStarted | AttemptEnded | IterateEvaluated | LinearSolve | LineSearchTrial | StepLength | Cut


class Observer(Protocol):
    """What a solve asks of an observer: take one event."""

    def notify(self, event: Event) -> None: ...


class NullObserver:
    """The observer of an unwatched solve: it takes every event and does nothing."""

    def notify(self, event: Event) -> None:
        return None


NULL_OBSERVER = NullObserver()


@dataclass
class Recording:
    """An observer that keeps every event in ``events``, in order (what it keeps: the events as they are)."""

    events: list = field(default_factory=list)

    def notify(self, event: Event) -> None:
        self.events.append(event)

    def of(self, kind: type) -> list:
        """The events of one class, in order."""
        return [event for event in self.events if isinstance(event, kind)]

    def attempts(self) -> list[list]:
        """The events grouped by attempt: each list from its AttemptStarted to its AttemptEnded."""
        groups: list[list] = []
        for event in self.events:
            if isinstance(event, AttemptStarted):
                groups.append([])
            if groups:
                groups[-1].append(event)
        return groups


def relative_to(value: float, reference: float) -> float:
    """value / reference, NaN when the reference is 0 (a line search's g(0) or residual of 0)."""
    return value / reference if reference else float(np.nan)
