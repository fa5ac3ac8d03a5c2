"""A step's first iterate besides the tangent predictor's (NewtonSettings.predictor "extrapolate" and "nearer"):
the committed state moved on along the last step, if that step was easy, then put on the prescribed values and
the constraints; and, for "nearer", the hindsight that picks which of the two starts the next step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .discretisation import Discretisation
from .problem import SolverState
from .protocol import tangent_at_hand
from .settings import NewtonSettings

EXTRAPOLATING = ("extrapolate", "nearer")


@dataclass
class Starts:
    """The first iterates (n,) a step's attempt made or could have made at no REV run, None where not made:
    the extrapolation's and the tangent predictor's; ``leads``: whether the attempt started from the first."""

    extrapolated: np.ndarray | None = None
    tangent: np.ndarray | None = None
    leads: bool = False

    def extrapolation_leads(self, converged: np.ndarray, free: np.ndarray, otherwise: bool) -> bool:
        """Whether predictor "nearer" starts the next step from the extrapolation: it came nearer the attempt's
        ``converged`` unknowns (n,) than the tangent predictor, on the ``free`` entries; ``otherwise`` when the
        attempt did not make both."""
        if self.extrapolated is None or self.tangent is None:
            return otherwise
        extrapolated = np.linalg.norm((converged - self.extrapolated)[free])
        return bool(extrapolated < np.linalg.norm((converged - self.tangent)[free]))


def extrapolated_start(
    disc: Discretisation, settings: NewtonSettings, state: SolverState, increment: float, lam: float
) -> tuple[np.ndarray, np.ndarray, Starts]:
    """The unknowns (n,) and multipliers (n_c,) an attempt starts from, and its Starts: the committed ones, or,
    when the predictor extrapolates after an easy step (and with "nearer", when the extrapolation came nearer
    on that step), those moved on by the last step's increments scaled to ``increment``, then put on the
    prescribed values at lam (so that no jump is left for the tangent predictor) and on the constraints."""
    u, mu = disc.unknowns.of_state(state), state.multipliers.copy()
    if settings.predictor not in EXTRAPOLATING or state.previous_displacement is None or not state.previous_increment:
        return u, mu, Starts()
    ratio = increment / state.previous_increment
    layout = disc.unknowns
    moved, reactions = u.copy(), mu.copy()
    n_u = layout.n_u  # the displacement part: v is set by the link below
    moved[:n_u] += ratio * (u[:n_u] - state.previous_displacement.reshape(-1))
    if state.previous_multipliers is not None:  # None: a checkpoint written before they were kept
        reactions += ratio * (mu - state.previous_multipliers)  # the reactions go on as the displacement does
    moved[layout.fixed] = layout.bc.prescribed(lam)[layout.fixed]
    moved = _onto_constraints(disc, state, moved, lam)
    leads = settings.predictor == "extrapolate" or state.extrapolation_leads
    starts = Starts(extrapolated=moved.copy(), leads=leads)
    return (moved, reactions, starts) if leads else (u, mu, starts)


def tangent_start(
    disc: Discretisation, settings: NewtonSettings, state: SolverState, lam: float, factor: float | None
) -> np.ndarray | None:
    """The tangent predictor's first iterate (n,) from the committed state, for the hindsight of an attempt
    that started from the extrapolation: made only with predictor "nearer" and a tangent at hand (no REV run;
    never a refreshed tangent), else None. ``factor``: the attempt's stabilisation."""
    if settings.predictor != "nearer" or not tangent_at_hand(disc.problem.material):
        return None
    committed = disc.unknowns.of_state(state)
    jump = disc.unknowns.bc.prescribed(lam)[disc.unknowns.fixed] - committed[disc.unknowns.fixed]
    if not np.any(jump):  # as in the attempt: no prescribed increment, no predictor, the committed state
        return committed
    return disc.predict(committed, state.multipliers, lam, jump, settings.trust_radius, 0.0, factor).u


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
