"""What follows a failed attempt of a step: the material settles its committed states, the same increment is
tried with a fresh tangent or stabilised, or the increment is cut (fem.solver)."""

from __future__ import annotations

import logging

from .discretisation import Discretisation
from .errors import AttemptFailed
from .problem import SolverState
from .protocol import forget_tangent, holds_earlier_tangent, settle_committed
from .settings import NewtonSettings

logger = logging.getLogger("fem.solver")  # the solver's own log lines


def remedy(
    disc: Discretisation,
    settings: NewtonSettings,
    state: SolverState,
    lam: float,
    failure: AttemptFailed,
    last: bool,
    stabilise: bool,
) -> str:
    """After a failed attempt (the material reverted): "settled", "fresh tangent" or "stabilised" (the same
    increment again), or "cut" (a smaller one, or the end of the run when the attempt was the ``last``)."""
    material = disc.problem.material
    earlier = holds_earlier_tangent(material)
    forget_tangent(material)
    material.revert()
    if settle_committed(material):
        # Once a step (the material says): a state collapsing by itself does part of its collapse at rest
        # and the same increment is tried from there, converged to the tolerance as any other.
        logger.warning(
            "step %d to lam=%.6g failed (%s); the material settles its committed states at rest and the same "
            "increment is tried again", state.step + 1, lam, failure,
        )  # fmt: skip
        return "settled"
    if last and earlier and settings.retry_fresh_tangent:
        # The run would stop: the same increment once more with the material's fresh tangent
        # (measured at paper size on the rough case: a held secant tangent failed there where a
        # resume, which starts from the fresh one, converged in 2 iterates and carried on). An
        # attempt that already ran on the fresh one (after a cut, in a branched run, or after its
        # predictor's refresh) would only fail again bit for bit: the localising 3x6 mesh's last step did.
        logger.warning(
            "step %d to lam=%.6g failed (%s) with the tangent held from earlier steps; trying it again "
            "with the material's fresh tangent", state.step + 1, lam, failure,
        )  # fmt: skip
        return "fresh tangent"
    if last and settings.stabilisation is not None and not stabilise:
        logger.warning(
            "step %d to lam=%.6g failed (%s); trying it again stabilised (springs of %g x the operator's "
            "mean diagonal at the committed state)", state.step + 1, lam, failure, settings.stabilisation,
        )  # fmt: skip
        return "stabilised"
    return "cut"
