"""What Newton and an acceptance policy both speak of: an iterate, the outcome of a test, the floor limit.

A leaf module (it imports nothing of fem): ``fem.newton`` (the iterations) and ``fem.acceptance`` (what a
stalled attempt may keep) both build on it, and ``fem.newton`` takes its acceptance policy from
``fem.acceptance``, never the other way round.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from numpy import ndarray

__all__ = ["Iterate", "Outcome", "floor_limit"]


class Outcome(enum.Enum):
    """What the convergence test and the acceptance policy say of an iterate or an attempt."""

    CONVERGED = "converged"
    CONTINUE = "continue"
    DIVERGED = "diverged"
    STALLED = "stalled"
    ACCEPTED_AT_FLOOR = "accepted at the noise floor"
    MEASURED_FLOOR = "converged at the measured floor"


@dataclass
class Iterate:
    """One iterate: unknowns x (n,), multipliers (n_c,), residual vector r (n,) including the constraint
    forces, its relative residual, whether the constraints hold, whether the caller's ``data`` (opaque
    to Newton: the material's response) already holds a tangent."""

    x: ndarray
    multipliers: ndarray
    r: ndarray
    residual: float
    constraints_ok: bool
    has_tangent: bool
    data: Any = None
    floor: float = 0.0  # the relative residual the material's measured noise alone makes (0: none measured)


def floor_limit(floor_multiple: float | None, cap: float | None, floor: float) -> float:
    """The residual an iterate of measured floor ``floor`` may be accepted at: floor_multiple x floor,
    capped by ``cap`` (acceptable_residual) when set; 0 without floor_multiple."""
    if floor_multiple is None:
        return 0.0
    limit = floor_multiple * floor
    return limit if cap is None else min(limit, cap)
