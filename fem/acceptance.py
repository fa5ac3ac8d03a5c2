"""Acceptance of iterates for noisy materials: the measured floor and the stalled attempt's best iterate.

A DEM REV's relaxed stress is known only to the scale at which it still moves at the end of its relaxation
(its *noise*, a material's optional ``stress_noise``). The discretisation assembles that noise like the
residual into a floor (``Iterate.floor``, a relative residual); Newton converges an iterate at that floor
(fem.newton.at_measured_floor), and ``FloorAcceptance`` decides what a stalled or failed attempt may keep.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy import ndarray

from .iterates import Iterate, Outcome, floor_limit

#: A residual is progress when below this fraction of the last progress (FloorAcceptance's stall test).
STALL_PROGRESS = 0.9


@dataclass
class Candidate:
    """An iterate kept by an acceptance policy, with the norms of the attempt up to it and its floor."""

    residual: float
    iterate: int
    x: ndarray
    multipliers: ndarray
    residuals: list[float]
    energies: list[float]
    floor: float = 0.0


class AcceptancePolicy(Protocol):
    """What Newton asks of an acceptance policy (``FloorAcceptance``)."""

    acceptable_residual: float

    def reset(self) -> None: ...

    def observe(self, k: int, iterate: Iterate, residuals: list[float], energies: list[float]) -> Outcome: ...

    def stall_message(self, k: int, residual: float) -> str: ...

    def fallback(self) -> Candidate | None: ...

    def limit(self, candidate: Candidate) -> float: ...


@dataclass
class FloorAcceptance:
    """Stalled-attempt acceptance (NewtonSettings.acceptable_residual): an attempt that fails, or whose
    residual makes no STALL_PROGRESS progress for ``stall_iterations`` iterates, keeps its best iterate
    (lowest residual, constraints holding) when that one's residual is <= ``acceptable_residual`` and,
    with ``floor_multiple``, <= floor_multiple x the iterate's own measured floor; with ``floor_acceptance``
    also when, above that, it is <= floor_acceptance x its floor and <= ``floor_acceptance_cap``.

    Newton calls ``reset`` at the start of each attempt, ``observe`` at every iterate after the
    predictor, and ``fallback`` when the attempt failed.
    """

    acceptable_residual: float
    stall_iterations: int
    floor_multiple: float | None = None
    floor_acceptance: float | None = None
    floor_acceptance_cap: float = 0.1
    best: Candidate | None = field(default=None, init=False)
    progress_residual: float = field(default=np.inf, init=False)
    progress_iterate: int = field(default=0, init=False)

    def reset(self) -> None:
        self.best, self.progress_residual, self.progress_iterate = None, np.inf, 0

    def observe(self, k: int, iterate: Iterate, residuals: list[float], energies: list[float]) -> Outcome:
        """Note iterate k (whose norms are not yet in residuals, energies); STALLED or CONTINUE."""
        if not iterate.constraints_ok:
            return Outcome.CONTINUE
        residual = iterate.residual
        if self.best is None or residual < self.best.residual:
            self.best = Candidate(
                residual, k, iterate.x.copy(), iterate.multipliers.copy(), [*residuals, residual],
                [*energies, np.nan], iterate.floor,
            )  # fmt: skip
        if residual < STALL_PROGRESS * self.progress_residual:
            self.progress_residual, self.progress_iterate = residual, k
        if k - self.progress_iterate >= self.stall_iterations:
            # Accepted by fallback() when the best is acceptable; otherwise the step is cut at once.
            return Outcome.STALLED
        return Outcome.CONTINUE

    def stall_message(self, k: int, residual: float) -> str:
        return (
            f"residual {residual:.3e}: no {1 - STALL_PROGRESS:.0%} progress on "
            f"{self.progress_residual:.3e} (iterate {self.progress_iterate}) for "
            f"{k - self.progress_iterate} iterates"
        )

    def limit(self, candidate: Candidate) -> float:
        """The residual up to which ``candidate`` may be kept."""
        if self.floor_multiple is None:
            limit = self.acceptable_residual
        else:
            limit = floor_limit(self.floor_multiple, self.acceptable_residual, candidate.floor)
        if self.floor_acceptance is None:
            return limit
        return max(limit, floor_limit(self.floor_acceptance, self.floor_acceptance_cap, candidate.floor))

    def fallback(self) -> Candidate | None:
        """The iterate to accept after a failed or stalled attempt, or None."""
        if self.best is None or self.best.residual > self.limit(self.best):
            return None
        return self.best
