"""What Newton, an acceptance policy and an observer all speak of: an iterate, the outcome of a test, the
floor limit, and what an iterate of the discretisation carries (``Iterate.data``: a ``Linearisation``).

A leaf module (of fem it imports only ``fem.stabilisation``): ``fem.newton`` (the iterations),
``fem.acceptance`` (what a stalled attempt may keep) and ``fem.observer`` (the events of a solve) build on
it; ``fem.newton`` takes its acceptance policy from ``fem.acceptance``, never the other way round.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from numpy import ndarray

from .stabilisation import Stabilisation

__all__ = ["Evaluation", "Iterate", "Linearisation", "Outcome", "floor_limit"]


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


@dataclass
class Evaluation:
    """The material's response at one iterate: F, P (n_gp, 2, 2), A (n_gp, 2, 2, 2, 2) or None, and the
    noise of P (n_gp, 2, 2) when the material measures it (Material.stress_noise), else None."""

    F: ndarray
    P: ndarray
    A: ndarray | None
    noise: ndarray | None = None


@dataclass
class Linearisation:
    """What the tangent and the correction of an iterate need (``Iterate.data``).

    u: (n_dofs,) the displacement; R_free: (n_free,) f_int - f_ext on the free DOFs (no constraint
    forces; with a stabilised attempt's force); violation: (n_constraints,) C u - d(lam); f_int: (n_dofs,).
    """

    u: ndarray
    lam: float
    evaluation: Evaluation
    f_int: ndarray
    R_free: ndarray
    violation: ndarray
    stabilisation: Stabilisation | None = None  # its force is in R_free, its stiffness in the operator
