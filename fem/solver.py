"""Quasi-static total-Lagrangian load stepping: milestones, predictors, step cutting and growth, restart.

The iterations of a step are ``fem.newton``'s over ``fem.discretisation``'s callables. One material
evaluation per Newton iterate (tangent included); reporting reuses the converged evaluation, so a step
costs exactly (iterations + 1) evaluations, plus line-search trials when asked (and, with predictor
"nearer" starting from the extrapolation, the tangent predictor's made beside it at the committed state).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .acceptance import FloorAcceptance
from .assembly import cauchy_from
from .discretisation import Discretisation, Prediction
from .errors import AttemptFailed, ConvergenceError, EquilibriumError, SettingsError
from .newton import NewtonResult, Outcome, newton
from .observer import (
    NULL_OBSERVER,
    AttemptEnded,
    AttemptStarted,
    Cut,
    IterateEvaluated,
    LinearSolve,
    Observer,
    StepLength,
)
from .predictor import Starts, extrapolated_start, tangent_start
from .problem import Problem, SolveResult, SolverState, StepFields, StepRecord
from .remedies import remedy
from .settings import NewtonSettings, Stepping
from .stabilisation import Stabilisation

logger = logging.getLogger(__name__)

__all__ = [
    "ConvergenceError",
    "NewtonSettings",
    "Problem",
    "SolveResult",
    "SolverState",
    "StepFields",
    "StepRecord",
    "Stepping",
    "solve",
]

# Relative slack of the increment comparisons: 0.9 - 0.8 halved twice is 0.0249999..., which is 0.025.
INCREMENT_SLACK = 1e-9


def solve(
    problem: Problem,
    stepping: Stepping | None = None,
    newton: NewtonSettings | None = None,
    *,
    start: SolverState | None = None,
    on_step: Callable[[StepRecord, StepFields], None] | None = None,
    keep_fields: bool = True,
    observer: Observer | None = None,
) -> SolveResult:
    """Solve the problem through the milestones of ``stepping``.

    material.commit() is called once per converged step, material.revert() after every failed attempt.
    ``start`` continues from a checkpointed SolverState exactly as if uninterrupted (the material must be
    in its matching committed state); history then holds only the new steps. ``observer`` is told of
    every attempt, iterate, linear solve, line-search trial and cut (fem.observer); it changes nothing.

    Raises:
        ConvergenceError: a step failed with the smallest increment; carries the last converged state.
        EquilibriumError: the prestressed reference state (Problem.initial_stress) is not balanced.
    """
    stepping = Stepping() if stepping is None else stepping
    newton = NewtonSettings() if newton is None else newton
    disc = Discretisation(problem, newton.residual_norm)
    observer = NULL_OBSERVER if observer is None else observer
    state, imbalance = _initial_state(disc, stepping, start)
    history: list[StepRecord] = []
    fields: list[StepFields] = []
    while state.milestone < len(stepping.milestones):
        started = time.perf_counter()
        evaluations_before = disc.evaluations
        result, step = _converge_step(disc, stepping, newton, state, history, observer)
        problem.material.commit()
        state, record, step_fields = _converged_step(disc, stepping, state, result, step)
        record.wall_time = time.perf_counter() - started
        record.evaluations = disc.evaluations - evaluations_before
        # A converged iterate that asked for no tangent (tangent_on_demand) has no Newton energy: "-".
        energy = "-" if np.isnan(record.energies[-1]) else f"{record.energies[-1]:.2e}"
        stabilised = f", stabilising force {record.stabilising:.2e}" if record.stabilising else ""
        logger.info(
            "step %d lam=%.6g: %d iterations, residual %.2e, energy %s, %d cut(s)%s",
            record.step, record.load_factor, record.iterations, record.residual, energy, record.cuts, stabilised,
        )  # fmt: skip
        history.append(record)
        if keep_fields:
            fields.append(step_fields)
        if on_step is not None:
            on_step(record, step_fields)
    return SolveResult(history, state, fields, imbalance)


def _initial_state(disc: Discretisation, stepping: Stepping, start: SolverState | None):
    """The state to step from, and the relative imbalance of a prestressed reference (None otherwise)."""
    n_nodes, n_constraints, n_v = disc.mesh.n_nodes, disc.unknowns.n_constraints, disc.unknowns.n_v
    problem = disc.problem
    if start is not None:
        state = start.copy()
        if state.displacement.shape != (n_nodes, 2):
            raise SettingsError(f"start.displacement has shape {state.displacement.shape}, expected {(n_nodes, 2)}")
        if len(state.multipliers) != n_constraints:
            raise SettingsError(f"start.multipliers has {len(state.multipliers)} entries, expected {n_constraints}")
        if len(state.micro_gradient) != n_v:
            raise SettingsError(f"start.micro_gradient has {len(state.micro_gradient)} entries, expected {n_v}")
        return state, None
    largest = stepping.largest_increment
    state = SolverState(
        displacement=np.zeros((n_nodes, 2)),
        increment=min(abs(stepping.milestones[0]), largest) or largest,
        multipliers=np.zeros(n_constraints),
        micro_gradient=np.zeros(n_v),
    )
    if problem.initial_stress is None:
        return state, None
    imbalance = disc.initial_imbalance(problem.initial_stress)
    logger.info("prestressed reference state: relative imbalance %.3e", imbalance)
    if imbalance > problem.equilibrium_tolerance:
        raise EquilibriumError(
            f"the initial stress {problem.initial_stress.tolist()} is not balanced by the loads at lam = 0: "
            f"relative imbalance {imbalance:.3e} > equilibrium_tolerance {problem.equilibrium_tolerance:g}"
        )
    return state, imbalance


def next_increment(load_factor: float, target: float, size: float) -> tuple[float, float, bool]:
    """The next step from load_factor towards the milestone ``target`` with |increment| <= size:
    (increment, lam, reaches), where ``reaches`` says lam is the milestone itself."""
    remaining = target - load_factor
    reaches = abs(remaining) <= size * (1 + INCREMENT_SLACK)
    increment = remaining if reaches else np.copysign(size, remaining)
    lam = target if reaches else load_factor + increment
    return increment, lam, reaches


@dataclass(frozen=True)
class _Step:
    """The successful attempt of a step: its increment and lam, whether lam is the milestone, the
    |increment| allowed (what grows), and the failed attempts before it."""

    increment: float
    lam: float
    reaches: bool
    size: float
    cuts: int
    starts: Starts


def _converge_step(
    disc: Discretisation,
    stepping: Stepping,
    settings: NewtonSettings,
    state: SolverState,
    history: list,
    observer: Observer = NULL_OBSERVER,
) -> tuple[NewtonResult, _Step]:
    """Attempt the next step, cutting the increment after every failure down to the smallest increment."""
    target = stepping.milestones[state.milestone]
    size, cuts, stabilise, kind = state.increment, 0, False, "first"
    while True:
        increment, lam, reaches = next_increment(state.load_factor, target, size)
        last = (
            abs(increment) * stepping.cut_factor < stepping.smallest_increment * (1 - INCREMENT_SLACK)
            or increment == 0.0
        )
        try:
            result, starts = _watched_attempt(disc, settings, state, lam, increment, last, stabilise, observer, kind)
            return result, _Step(increment, lam, reaches, size, cuts, starts)
        except AttemptFailed as failure:
            kind = remedy(disc, settings, state, lam, failure, last, stabilise)
            stabilise = stabilise or kind == "stabilised"
            if kind == "cut":
                cuts += 1
                size = abs(increment) * stepping.cut_factor
                logger.warning(
                    "step %d to lam=%.6g failed (%s); cutting the increment to %.3e",
                    state.step + 1, lam, failure, size,
                )  # fmt: skip
                if last:
                    raise ConvergenceError(
                        f"step {state.step + 1} from lam={state.load_factor:.6g} failed with increment "
                        f"{abs(increment):.3e} (next {size:.3e} < the smallest increment "
                        f"{stepping.smallest_increment:g}, Stepping's min_increment or max_cuts): {failure}",
                        last_state=state.copy(),
                        history=history,
                    ) from None
            following = size if kind == "cut" else abs(increment)
            observer.notify(Cut(state.step + 1, float(lam), float(increment), kind, float(following), str(failure)))


def _watched_attempt(
    disc: Discretisation,
    settings: NewtonSettings,
    state: SolverState,
    lam: float,
    increment: float,
    last: bool,
    stabilise: bool,
    observer: Observer,
    kind: str,
) -> tuple[NewtonResult, Starts]:
    """``_attempt``, its start and end told to ``observer`` (``kind``: what started it, fem.observer)."""
    step = state.step + 1
    observer.notify(AttemptStarted(step, float(lam), float(increment), state.displacement, kind))
    started = time.perf_counter()
    try:
        result, starts = _attempt(disc, settings, state, lam, increment, last, stabilise, observer)
    except AttemptFailed as failure:
        wall = time.perf_counter() - started
        observer.notify(AttemptEnded(step, float(lam), False, failure.outcome, None, str(failure), wall))
        raise
    wall = time.perf_counter() - started
    observer.notify(AttemptEnded(step, float(lam), True, result.outcome, result.iterations, "", wall))
    return result, starts


def _attempt(
    disc: Discretisation,
    settings: NewtonSettings,
    state: SolverState,
    lam: float,
    increment: float,
    last: bool,
    stabilise: bool = False,
    observer: Observer = NULL_OBSERVER,
) -> tuple[NewtonResult, Starts]:
    """One Newton attempt from the converged ``state`` to load factor lam (predictor, then Newton), and the
    first iterates it made (fem.predictor); ``last``: no cut may follow it (the run stops if it fails), the
    only attempt floor_acceptance applies to; ``stabilise``: with NewtonSettings.stabilisation's springs."""
    bc = disc.unknowns
    u, mu, starts = extrapolated_start(disc, settings, state, increment, lam)
    factor = settings.stabilisation if stabilise else None
    if starts.leads:  # before any evaluation away from the committed state: a held tangent learns nothing from it
        starts.tangent = tangent_start(disc, settings, state, lam, factor)
    # With the tangent predictor (and the extrapolating one when it has no step to follow) the prescribed
    # increment enters through the first linear solve; an extrapolated start is on it already.
    jump = bc.bc.prescribed(lam)[bc.fixed] - u[bc.fixed]
    if settings.predictor == "dirichlet":
        u[bc.fixed] += jump
        jump = np.zeros_like(jump)
    first, residuals, energies, springs = 0, (), (), None
    # An extrapolated start carries the last step's imbalance, which the tangent predictor's solve removes:
    # with "nearer" it is corrected once by the same predictor, so no step is accepted at it uncorrected.
    if np.any(jump != 0.0) or (starts.leads and settings.predictor == "nearer"):
        # The predictor's iterate (the unchanged state) is not a candidate: Newton's norms start after it.
        predicted = disc.predict(u, mu, lam, jump, settings.trust_radius, settings.refresh_below, factor)
        _tell_prediction(observer, predicted)
        u, mu, residual, springs = predicted.u, predicted.mu, predicted.iterate.residual, predicted.springs
        first, residuals, energies = 1, (residual,), (0.0,)
        start = "the extrapolation's, corrected by the tangent" if starts.leads else "tangent predictor"
        logger.debug("  lam=%.6g iterate 0 (%s): residual %.3e", lam, start, residual)
    if starts.extrapolated is not None and not starts.leads:  # the hindsight's other start
        starts.tangent = u.copy()
    acceptance = None
    if settings.acceptable_residual is not None:
        acceptance = FloorAcceptance(
            settings.acceptable_residual, settings.stall_iterations, settings.floor_multiple,
            settings.floor_acceptance if last else None, settings.floor_acceptance_cap,
        )  # fmt: skip
    if factor is not None and springs is None:  # no predictor ran: the operator at the committed state
        committed = disc.unknowns.of_state(state)
        operator = disc.tangent(disc.residual(committed, state.multipliers, lam, tangent=True))
        springs = Stabilisation.of(factor, operator, bc.free, committed)
    system = disc.system(u, lam, settings.trust_radius, springs)
    result = newton(
        system, settings, u[bc.free], mu,
        acceptance=acceptance, first=first, residuals=residuals, energies=energies, label=f"lam={lam:.6g}",
        observer=observer,
    )  # fmt: skip
    return result, starts


def _tell_prediction(observer: Observer, predicted: Prediction) -> None:
    """The tangent predictor as iterate 0 of its attempt: its evaluation, linear solve and step length."""
    iterate = predicted.iterate
    observer.notify(IterateEvaluated(0, iterate, predictor=True))
    observer.notify(LinearSolve(0, predicted.operator, predicted.response, predicted.mu, iterate))
    norm = predicted.step_length * float(np.linalg.norm(predicted.response))
    observer.notify(StepLength(0, predicted.step_length, norm))


def _stabilised_record(disc: Discretisation, lin, committed: np.ndarray) -> dict[str, float]:
    """The step's work f_int . du (the converged internal forces over its displacement increment) and, for
    a stabilised step, the relative norm of the springs' force left in it, their work and the true residual
    (the material's alone: the residual Newton converged is the material's plus the springs')."""
    record = {"work": float(np.dot(lin.f_int, lin.u - committed.reshape(-1)))}
    if lin.stabilisation is not None:
        x = lin.u[disc.unknowns.free]
        f_ext = disc.external_force(lin.u, lin.lam)
        record["stabilising"] = disc.relative_residual(lin.stabilisation.force(x), lin.f_int, f_ext)
        record["stabilising_work"] = lin.stabilisation.work(x)
        true = lin.R_free - lin.stabilisation.force(x)
        record["imbalance"] = disc.relative_residual(true, lin.f_int, f_ext)
    return record


def _sized_by_the_gauss_points(
    disc: Discretisation, stepping: Stepping, state: SolverState, F: np.ndarray, increment: float, size: float
) -> float:
    """``size`` capped so that the next step asks no Gauss point for more than stepping.target_dF, at the
    strain concentration of the step just converged (F (n_gp, 2, 2) its deformation gradients)."""
    committed_F = disc.assembler.deformation_gradient(state.displacement)
    largest = float(np.abs(F - committed_F).max())
    if largest == 0.0 or increment == 0.0:
        return size
    sized = stepping.target_dF * abs(increment) / largest
    if sized < size:
        logger.debug(
            "next increment %.3e (target_dF %.1e at max |dF| %.2e per unit lam)",
            sized, stepping.target_dF, largest / abs(increment),
        )  # fmt: skip
    return max(min(size, sized), stepping.smallest_increment)


def _converged_step(
    disc: Discretisation, stepping: Stepping, state: SolverState, result: NewtonResult, step: _Step
) -> tuple[SolverState, StepRecord, StepFields]:
    """The new state, the step's record (wall_time, evaluations: the caller's) and its fields."""
    lin = result.iterate.data
    ev = lin.evaluation
    next_size = step.size
    # A step accepted at the noise floor was not easy, however few its iterates: its imbalance is the
    # next step's start (measured on the rough-platen case: 1.2e-2, 1.7e-2, 2.0e-2 in three grown steps).
    easy = result.outcome is Outcome.CONVERGED and result.iterations <= stepping.easy_iterations
    if easy:
        next_size = min(next_size * stepping.grow_factor, stepping.largest_increment)
    if stepping.target_dF is not None:
        next_size = _sized_by_the_gauss_points(disc, stepping, state, ev.F, step.increment, next_size)
    displacement, micro = disc.unknowns.split(lin.u)
    new_state = SolverState(
        displacement=displacement.reshape(-1, 2).copy(),
        load_factor=float(step.lam),
        step=state.step + 1,
        increment=float(next_size),
        milestone=state.milestone + (1 if step.reaches else 0),
        multipliers=result.iterate.multipliers.copy(),
        previous_displacement=state.displacement.copy(),
        previous_multipliers=state.multipliers.copy(),
        # Only a step whose response was smooth (easy) is a path to extrapolate along (NewtonSettings.predictor).
        previous_increment=float(step.increment) if easy else 0.0,
        extrapolation_leads=step.starts.extrapolation_leads(lin.u, disc.unknowns.free, state.extrapolation_leads),
        micro_gradient=micro.copy(),
    )
    record = StepRecord(
        step=new_state.step,
        load_factor=new_state.load_factor,
        iterations=result.iterations,
        residuals=result.residuals,
        energies=result.energies,
        boundary_forces=disc.boundary_forces(lin.f_int, result.iterate.multipliers),
        mean_cauchy=disc.mean_cauchy(ev.F, ev.P),
        wall_time=0.0,
        cuts=step.cuts,
        evaluations=0,
        increment=float(step.increment),
        noise_floor=result.outcome is Outcome.ACCEPTED_AT_FLOOR,
        floor=result.iterate.floor,
        floor_converged=result.outcome is Outcome.MEASURED_FLOOR,
        **_stabilised_record(disc, lin, disc.unknowns.of_state(state)),
    )
    fields = StepFields(
        new_state.step, new_state.load_factor, ev.F, ev.P, cauchy_from(ev.F, ev.P), new_state.displacement,
        new_state.copy(),
    )  # fmt: skip
    return new_state, record, fields
