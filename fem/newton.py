"""Newton-Raphson over plain callables, its pure convergence test, and convergence at a measured floor.

Newton knows nothing of meshes: a ``NewtonSystem`` gives the residual of an iterate (unknowns x and
multipliers mu), the operator (tangent) at an iterate and the correction it gives. The caller may pass
another ``tangent`` callable, asked at every iterate (a tangent reused over a step, a secant update, a
positive-definite fallback), and an acceptance policy for noisy materials (fem.acceptance). An iterate
whose residual is at the floor its material's measured noise makes (``Iterate.floor``) is converged
there when NewtonSettings.floor_multiple asks for it (``at_measured_floor``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy import ndarray

from .acceptance import AcceptancePolicy
from .errors import AttemptFailed
from .iterates import Iterate, Outcome, floor_limit
from .observer import NULL_OBSERVER, IterateEvaluated, LinearSolve, LineSearchTrial, Observer, StepLength, relative_to
from .settings import NewtonSettings

logger = logging.getLogger(__name__)

#: No assembled relative residual falls below ROUND_OFF_FACTOR * eps * sqrt(n_unknowns) (measured: Newton
#: on a Neo-Hookean rough compression to 30 % bottoms out at 3.7-4.2 eps sqrt(n) for 42 to 1666 DOFs; at
#: small loads the floor is higher, the stress itself cancelling to round-off, F - F^-T).
ROUND_OFF_FACTOR = 4.0


@dataclass(frozen=True)
class NewtonSystem:
    """Newton's callables at one load factor.

    residual(x, mu, tangent) -> Iterate (tangent: also compute what the operator needs);
    tangent(iterate) -> operator (may evaluate the material again; sets iterate.has_tangent);
    correction(operator, iterate) -> (dx (n,), new total multipliers (n_c,));
    step_limit(x, dx) -> the largest step length s in (0, 1] along dx that the caller allows (a trust
    region), or None for no limit.
    All raise AttemptFailed for an unusable iterate.
    """

    residual: Callable[[ndarray, ndarray, bool], Iterate]
    tangent: Callable[[Iterate], Any]
    correction: Callable[[Any, Iterate], tuple[ndarray, ndarray]]
    step_limit: Callable[[ndarray, ndarray], float] | None = None


@dataclass
class NewtonResult:
    """A successful attempt: outcome CONVERGED, MEASURED_FLOOR or ACCEPTED_AT_FLOOR, the iterate taken, its index
    (corrections before it), and the relative residual and energy of every iterate up to it."""

    outcome: Outcome
    iterate: Iterate
    iterations: int
    residuals: list[float]
    energies: list[float]


def round_off_floor(n_unknowns: int) -> float:
    """A lower bound of the relative residual that double precision reaches with n_unknowns unknowns."""
    return ROUND_OFF_FACTOR * float(np.finfo(float).eps) * float(np.sqrt(max(n_unknowns, 1)))


def at_measured_floor(settings: NewtonSettings, iterate: Iterate, correction: float, change: float) -> bool:
    """Whether ``iterate`` (reached by a correction of norm ``correction``, the attempt having changed the
    unknowns by ``change`` in all) is converged at its measured floor (NewtonSettings.floor_multiple)."""
    limit = floor_limit(settings.floor_multiple, settings.acceptable_residual, iterate.floor)
    return iterate.constraints_ok and iterate.residual <= limit and correction <= settings.floor_correction * change


def convergence_test(
    settings: NewtonSettings,
    k: int,
    residual: float,
    energy: float,
    constraints_ok: bool,
    first_residual: float,
    floor: float = 0.0,
) -> Outcome:
    """The convergence test of iterate k (counted from the attempt's first): a pure function.

    CONVERGED by ``settings.criterion`` (see NewtonSettings; the energy is not tested at k = 0); when
    residual_tolerance is below the round-off ``floor`` the residual test cannot be met, and the energy
    test alone decides for the "both" and "residual" criteria. DIVERGED when the residual exceeds
    divergence_factor x first_residual (and the tolerance); CONTINUE otherwise.
    """
    if constraints_ok:
        residual_ok = residual <= settings.residual_tolerance
        if k == 0:
            if residual_ok and settings.criterion != "energy":
                return Outcome.CONVERGED
        else:
            energy_ok = energy <= settings.energy_tolerance
            criterion = settings.criterion
            if settings.residual_tolerance < floor and criterion in ("both", "residual"):
                criterion = "energy"
            converged = {
                "both": residual_ok and energy_ok,
                "residual": residual_ok,
                "energy": energy_ok,
                "either": residual_ok or energy_ok,
            }[criterion]
            if converged:
                return Outcome.CONVERGED
    if residual > settings.residual_tolerance and residual > settings.divergence_factor * first_residual:
        return Outcome.DIVERGED
    return Outcome.CONTINUE


@dataclass
class _History:
    """The norms of an attempt so far; ``first`` is the index of its first Newton iterate."""

    first: int
    residuals: list[float]
    energies: list[float]
    first_energy: float = 0.0
    first_residual: float = 0.0

    def relative_energy(self, k: int, energy: float, residual: float) -> float:
        """Iterate k's energy |dx . r| over the attempt's first (recorded, with its residual, at k = first)."""
        if k == self.first:
            self.first_energy, self.first_residual = energy, residual
        return energy / self.first_energy if self.first_energy > 0 else 0.0


def newton(
    system: NewtonSystem,
    settings: NewtonSettings,
    x: ndarray,
    mu: ndarray,
    *,
    acceptance: AcceptancePolicy | None = None,
    tangent: Callable[[Iterate], Any] | None = None,
    first: int = 0,
    residuals: tuple[float, ...] = (),
    energies: tuple[float, ...] = (),
    label: str = "",
    observer: Observer = NULL_OBSERVER,
) -> NewtonResult:
    """Newton's iterations from x, mu; raises AttemptFailed (outcome DIVERGED, STALLED or None).

    ``first`` iterates (a predictor's) came before, with norms ``residuals``, ``energies``; iterate
    numbers count them. ``tangent`` replaces system.tangent. With an ``acceptance`` policy, a failed or
    stalled attempt falls back on the policy's candidate (outcome ACCEPTED_AT_FLOOR). ``observer`` is told
    of every iterate, linear solve, line-search trial and step length (fem.observer).
    """
    history = _History(first, list(residuals), list(energies))
    steps = (system, settings, x, mu, history)
    if acceptance is None:
        return _iterate(*steps, None, tangent or system.tangent, label, observer)
    acceptance.reset()
    try:
        return _iterate(*steps, acceptance, tangent or system.tangent, label, observer)
    except AttemptFailed as failure:
        chosen = acceptance.fallback()
        if chosen is None:
            raise AttemptFailed(str(failure), failure.outcome) from None
        iterate = system.residual(chosen.x, chosen.multipliers, False)
        logger.warning(
            "step to %s: accepted iterate %d at the noise floor (residual %.2e <= %.2e: acceptable_residual "
            "%.2e, measured floor %.2e) after: %s",
            label, chosen.iterate, chosen.residual, acceptance.limit(chosen), acceptance.acceptable_residual,
            chosen.floor, failure,
        )  # fmt: skip
        return NewtonResult(Outcome.ACCEPTED_AT_FLOOR, iterate, chosen.iterate, chosen.residuals, chosen.energies)


def _converged_without_tangent(settings: NewtonSettings, k: int, first: int, iterate: Iterate) -> bool:
    """Stress only so far (tangent_on_demand): whether the residual alone declares iterate k converged,
    when it decides alone (the first iterate, or the "residual" and "either" criteria)."""
    decides = (k == first and settings.criterion != "energy") or settings.criterion in ("residual", "either")
    return decides and iterate.constraints_ok and iterate.residual <= settings.residual_tolerance


def _iterate(
    system: NewtonSystem,
    settings: NewtonSettings,
    x: ndarray,
    mu: ndarray,
    history: _History,
    acceptance: AcceptancePolicy | None,
    tangent: Callable[[Iterate], Any],
    label: str,
    observer: Observer,
) -> NewtonResult:
    """The iterations of one attempt (see ``newton``)."""
    residuals, energies, first = history.residuals, history.energies, history.first
    floor = round_off_floor(len(x))
    start, correction = x, np.inf
    for k in range(first, settings.max_iterations + first + 1):
        iterate = system.residual(x, mu, not settings.tangent_on_demand)
        observer.notify(IterateEvaluated(k, iterate))
        residual = iterate.residual
        if k > first and _converged_at_floor(settings, iterate, correction, start, label):
            residuals.append(residual)
            energies.append(float("nan"))
            return NewtonResult(Outcome.MEASURED_FLOOR, iterate, k, residuals, energies)
        if acceptance is not None and acceptance.observe(k, iterate, residuals, energies) is Outcome.STALLED:
            raise AttemptFailed(acceptance.stall_message(k, residual), Outcome.STALLED)
        if not iterate.has_tangent and _converged_without_tangent(settings, k, first, iterate):
            residuals.append(residual)
            energies.append(1.0 if k == first else float("nan"))
            return NewtonResult(Outcome.CONVERGED, iterate, k, residuals, energies)
        operator = tangent(iterate)
        dx, mu_new = system.correction(operator, iterate)
        observer.notify(LinearSolve(k, operator, dx, mu_new, iterate))
        energy = history.relative_energy(k, abs(float(dx @ iterate.r)), residual)
        residuals.append(residual)
        energies.append(energy)
        logger.debug("  %s iterate %d: residual %.3e energy %.3e", label, k, residual, energy)
        outcome = convergence_test(
            settings, k - first, residual, energy, iterate.constraints_ok, history.first_residual, floor
        )
        if outcome is Outcome.CONVERGED:
            if residual > settings.residual_tolerance and settings.criterion in ("both", "residual"):
                _warn_converged_by_energy(settings, label, floor, energy, residual)
            return NewtonResult(Outcome.CONVERGED, iterate, k, residuals, energies)
        if k == settings.max_iterations + first:
            break
        if outcome is Outcome.DIVERGED:
            raise AttemptFailed(
                f"diverged: residual {residual:.3e} > {settings.divergence_factor:g} x {history.first_residual:.3e}",
                Outcome.DIVERGED,
            )
        step_length = _step_length(system, settings, iterate, dx, mu_new, f"{label} iterate {k}", observer, k)
        correction = step_length * float(np.linalg.norm(dx))
        observer.notify(StepLength(k, step_length, correction))
        x = x + step_length * dx
        mu = mu + step_length * (mu_new - mu)
    raise AttemptFailed(
        f"no convergence in {settings.max_iterations} iterations (residual {residuals[-1]:.3e}, "
        f"energy {energies[-1]:.3e})"
    )


def _converged_at_floor(
    settings: NewtonSettings, iterate: Iterate, correction: float, start: ndarray, label: str
) -> bool:
    """Whether an iterate above the tolerance, reached by a correction of norm ``correction`` in an attempt
    that started at ``start``, is converged at its measured floor (logged when it is)."""
    if settings.floor_multiple is None or iterate.residual <= settings.residual_tolerance:
        return False
    if not at_measured_floor(settings, iterate, correction, float(np.linalg.norm(iterate.x - start))):
        return False
    logger.info(
        "step to %s: converged at the measured floor: residual %.2e <= %g x floor %.2e, last correction %.2e",
        label, iterate.residual, settings.floor_multiple, iterate.floor, correction,
    )  # fmt: skip
    return True


def _warn_converged_by_energy(
    settings: NewtonSettings, label: str, floor: float, energy: float, residual: float
) -> None:
    logger.warning(
        "step to %s: residual_tolerance %.1e is below the round-off floor (%.1e): converged by the energy test "
        "(energy %.3e <= %.1e) at residual %.3e",
        label, settings.residual_tolerance, floor, energy, settings.energy_tolerance, residual,
    )  # fmt: skip


def _step_length(
    system: NewtonSystem,
    settings: NewtonSettings,
    iterate: Iterate,
    dx: ndarray,
    mu_new: ndarray,
    where: str,
    observer: Observer = NULL_OBSERVER,
    k: int = 0,
) -> float:
    """The length of the correction dx from iterate k: the trust region's limit (AttemptFailed when it
    allows no step), then the line search of ``settings`` from there (its trials told to ``observer``)."""
    x, mu = iterate.x, iterate.multipliers
    step_length = 1.0 if system.step_limit is None else system.step_limit(x, dx)
    if step_length <= 0.0:
        raise AttemptFailed(f"{where}: the correction would leave the trust region at once", Outcome.STALLED)
    if step_length < 1.0:
        logger.debug("  %s: correction shortened to %.3g by the trust region", where, step_length)
    if settings.line_search and settings.line_search_rule == "residual":
        return residual_line_search(
            system, settings, x, mu, dx, mu_new, iterate.residual, step_length, observer=observer, k=k
        )
    if settings.line_search:
        return line_search(
            system, settings, x, mu, dx, mu_new, float(dx @ iterate.r), step_length, observer=observer, k=k
        )
    return step_length


#: Armijo's sufficient decrease of the residual line search: |r(s)| <= (1 - ARMIJO s) |r(0)|.
ARMIJO = 1e-4


def residual_line_search(
    system: NewtonSystem,
    settings: NewtonSettings,
    x: ndarray,
    mu: ndarray,
    dx: ndarray,
    mu_new: ndarray,
    residual: float,
    s: float = 1.0,
    *,
    observer: Observer = NULL_OBSERVER,
    k: int = 0,
) -> float:
    """Step length along dx by the relative residual itself (NewtonSettings.line_search_rule "residual"):
    the first s from ``s`` on, halving, with |r(s)| <= (1 - ARMIJO s) ``residual``; else the tested s of
    lowest residual (an unusable trial counts as infinite). Each trial is told to ``observer`` (iterate k)."""
    best_s, best = s, np.inf
    for _ in range(settings.line_search_max):
        try:
            trial = system.residual(x + s * dx, mu + s * (mu_new - mu), False).residual
        except AttemptFailed:
            trial = np.inf
        if np.isfinite(trial):
            observer.notify(LineSearchTrial(k, s, relative_to(trial, residual), trial))
        else:
            observer.notify(_refused(k, s))
        if trial <= (1.0 - ARMIJO * s) * residual:
            return s
        if trial < best:
            best_s, best = s, trial
        s *= 0.5
    return best_s


def line_search(
    system: NewtonSystem,
    settings: NewtonSettings,
    x: ndarray,
    mu: ndarray,
    dx: ndarray,
    mu_new: ndarray,
    g0: float,
    s: float = 1.0,
    *,
    observer: Observer = NULL_OBSERVER,
    k: int = 0,
) -> float:
    """Step length along dx from g(s) = dx . r(x + s dx) with stress-only evaluations, starting from s, the
    longest step allowed (the trust region's limit, or the full step): the first s with |g(s)| <=
    line_search_tolerance |g0|, by secant steps towards the root of g. A root beyond the longest step (a
    tangent too stiff) takes the longest step; an unusable trial halves s and bounds the steps after it. If
    no trial is accepted, the tested s of smallest |g| (the start when none could be tested, as the residual
    rule). Each trial is told to ``observer`` (iterate k)."""
    longest, best_s, best = s, s, np.inf
    for _ in range(settings.line_search_max):
        try:
            trial = system.residual(x + s * dx, mu + s * (mu_new - mu), False)
        except AttemptFailed:
            observer.notify(_refused(k, s))
            s *= 0.5
            longest = s
            continue
        g = float(dx @ trial.r)
        observer.notify(LineSearchTrial(k, s, relative_to(g, g0), trial.residual))
        if abs(g) <= settings.line_search_tolerance * abs(g0):
            return s
        if abs(g) < best:
            best_s, best = s, abs(g)
        ratio = g0 / (g0 - g) if g0 != g else 0.5  # the secant's root, in units of s
        if ratio > 1.0:  # g kept its sign and shrank: the root lies beyond s
            if s >= longest:
                return s
            s = min(s * ratio, longest)
        else:
            s = s * ratio if ratio > 0.1 else 0.5 * s
    return best_s


def _refused(k: int, s: float) -> LineSearchTrial:
    """A line-search trial the material refused (an unusable iterate)."""
    return LineSearchTrial(k, s, float("nan"), float("nan"))
