"""The extrapolating predictor's first iterate (NewtonSettings.predictor "extrapolate"): the committed state
moved on along the last step, if that step was easy, then put on the prescribed values and the constraints."""

from __future__ import annotations

import numpy as np

from .discretisation import Discretisation
from .problem import SolverState
from .protocol import tangent_at_hand
from .settings import NewtonSettings


def extrapolated_start(
    disc: Discretisation, settings: NewtonSettings, state: SolverState, increment: float, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """The committed unknowns (n,) and multipliers (n_c,), moved on by the last step's increments scaled to
    ``increment`` when the extrapolating predictor has an easy step to follow, then put on the prescribed
    values at lam (so that no jump is left for the tangent predictor) and on the constraints."""
    u, mu = disc.unknowns.of_state(state), state.multipliers.copy()
    if settings.predictor != "extrapolate" or state.previous_displacement is None or not state.previous_increment:
        return u, mu
    ratio = increment / state.previous_increment
    layout = disc.unknowns
    n_u = layout.n_u  # the displacement part: v is set by the link below
    u[:n_u] += ratio * (u[:n_u] - state.previous_displacement.reshape(-1))
    if state.previous_multipliers is not None:  # None: a checkpoint written before they were kept
        mu += ratio * (mu - state.previous_multipliers)  # the reactions go on as the displacement does
    u[layout.fixed] = layout.bc.prescribed(lam)[layout.fixed]
    return _onto_constraints(disc, state, u, lam), mu


def _onto_constraints(disc: Discretisation, state: SolverState, u: np.ndarray, lam: float) -> np.ndarray:
    """u (n,) moved by the correction of least energy in the committed state's tangent that makes C u = d(lam)
    hold (a right-hand side not linear in lam, an isochoric side; the second-gradient link): the extrapolated
    iterate may then converge without a correction, and a homogeneous field stays homogeneous. Only with a
    tangent that costs no evaluation (an analytic one, or one the material holds from earlier steps)."""
    layout = disc.unknowns
    violation = layout.C @ u - layout.constraint_rhs(lam)
    if not np.any(violation) or not tangent_at_hand(disc.problem.material):
        return u
    committed = disc.residual(layout.of_state(state), state.multipliers, lam, tangent=True)
    correction, _ = disc.solve_linear(disc.tangent(committed), np.zeros(len(layout.free)), violation)
    u[layout.free] += correction
    return u
