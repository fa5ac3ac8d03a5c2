"""fem.newton on its own: the pure convergence test, the noise-floor acceptance policy, Newton over
plain callables (a scalar equation), and a tangent the caller swaps."""

from __future__ import annotations

import numpy as np
import pytest

from fem.acceptance import FloorAcceptance
from fem.errors import AttemptFailed
from fem.newton import Iterate, NewtonSystem, Outcome, convergence_test, newton, round_off_floor
from fem.settings import NewtonSettings


def test_convergence_test_names_its_outcomes():
    both = NewtonSettings(residual_tolerance=1e-8, energy_tolerance=1e-16)
    assert convergence_test(both, 0, 1e-9, np.nan, True, 1e-9) is Outcome.CONVERGED  # energy not tested at k = 0
    assert convergence_test(both, 2, 1e-9, 1e-10, True, 1e-2) is Outcome.CONTINUE  # energy too large
    assert convergence_test(both, 2, 1e-9, 1e-17, True, 1e-2) is Outcome.CONVERGED
    assert convergence_test(both, 2, 1e-9, 1e-17, False, 1e-2) is Outcome.CONTINUE  # constraints violated
    assert convergence_test(both, 3, 2e3, 1.0, True, 1e-1) is Outcome.DIVERGED  # > 1e4 x the first residual
    either = NewtonSettings(criterion="either")
    assert convergence_test(either, 1, 1.0, 1e-17, True, 1.0) is Outcome.CONVERGED
    # Below the round-off floor the residual test cannot be met: the energy decides.
    tiny = NewtonSettings(residual_tolerance=1e-18)
    floor = round_off_floor(100)
    assert convergence_test(tiny, 2, 1e-14, 1e-17, True, 1e-2, floor) is Outcome.CONVERGED
    assert convergence_test(tiny, 2, 1e-14, 1e-17, True, 1e-2, 0.0) is Outcome.CONTINUE
    assert convergence_test(both, 2, 1e-7, 1e-17, True, 1e-2, floor) is Outcome.CONTINUE  # an attainable tolerance


def _candidate(residual, k=0):
    return Iterate(np.full(1, float(k)), np.zeros(0), np.zeros(1), residual, True, False)


def test_floor_acceptance_stalls_and_falls_back_on_the_best_iterate():
    policy = FloorAcceptance(acceptable_residual=1e-2, stall_iterations=2)
    policy.reset()
    residuals = [5e-2, 5e-3, 4.8e-3, 4.7e-3]
    outcomes = [policy.observe(k, _candidate(r, k), residuals[:k], [np.nan] * k) for k, r in enumerate(residuals)]
    # iterate 1 is progress (< 0.9 x 5e-2), 2 and 3 are not: stalled two iterates after it
    assert outcomes == [Outcome.CONTINUE, Outcome.CONTINUE, Outcome.CONTINUE, Outcome.STALLED]
    best = policy.fallback()
    assert best.iterate == 3 and best.residual == 4.7e-3 and best.residuals == residuals
    policy.reset()
    assert policy.fallback() is None
    policy.observe(0, _candidate(0.5), [], [])
    assert policy.fallback() is None  # above acceptable_residual: nothing to accept


def _scalar_system(calls):
    """x^3 = 8 as a NewtonSystem: residual r = x^3 - 8, tangent 3 x^2 (evaluated on demand)."""

    def residual(x, mu, tangent):
        calls.append(("residual", tangent))
        r = x**3 - 8.0
        return Iterate(x, mu, r, float(abs(r[0]) / 8.0), True, tangent, data=x)

    def tangent(iterate):
        calls.append(("tangent", iterate.has_tangent))
        iterate.has_tangent = True
        return 3.0 * iterate.data[0] ** 2

    return NewtonSystem(residual, tangent, lambda K, it: (-it.r / K, it.multipliers))


def test_newton_over_plain_callables_converges_quadratically():
    calls = []
    settings = NewtonSettings(residual_tolerance=1e-14, criterion="residual")
    result = newton(_scalar_system(calls), settings, np.array([3.0]), np.zeros(0))
    assert result.outcome is Outcome.CONVERGED
    assert result.iterate.x[0] == pytest.approx(2.0, rel=1e-14)
    r = np.array(result.residuals)
    assert r[-1] <= 1e-14 and np.all(r[1:-1] < r[:-2] ** 1.5)  # quadratic
    assert calls.count(("residual", True)) == result.iterations + 1


def test_a_swapped_tangent_is_asked_at_every_iterate():
    """A chord method: the caller's tangent (frozen at x0) replaces the system's; linear convergence."""
    asked = []

    def frozen(iterate):
        asked.append(iterate.x.copy())
        return 27.0  # 3 x0^2 at x0 = 3

    settings = NewtonSettings(residual_tolerance=1e-10, criterion="residual", max_iterations=60)
    result = newton(_scalar_system([]), settings, np.array([3.0]), np.zeros(0), tangent=frozen)
    assert result.outcome is Outcome.CONVERGED and result.iterate.x[0] == pytest.approx(2.0, rel=1e-9)
    assert len(asked) == result.iterations + 1 and result.iterations > 20  # Newton takes 5


def test_a_failed_attempt_names_its_outcome():
    settings = NewtonSettings(residual_tolerance=1e-14, criterion="residual", max_iterations=2)
    with pytest.raises(AttemptFailed, match="no convergence in 2 iterations") as caught:
        newton(_scalar_system([]), settings, np.array([30.0]), np.zeros(0))
    assert caught.value.outcome is None
    diverging = NewtonSettings(divergence_factor=1.5, max_iterations=5)
    with pytest.raises(AttemptFailed, match="diverged") as caught:
        newton(_scalar_system([]), diverging, np.array([0.01]), np.zeros(0))  # the first step overshoots
    assert caught.value.outcome is Outcome.DIVERGED


def _arctan_system(x_committed: float, refuse_beyond: float, radius: float | None):
    """atan(x) = 0, Newton's classic overshoot: from x = 1.5 the full step lands at -1.69. The 'material'
    refuses an x further than ``refuse_beyond`` from x_committed (AttemptFailed, like a REV asked for
    too large an increment); ``radius``: the trust region offered as step_limit."""

    def residual(x, mu, tangent):
        if abs(x[0] - x_committed) > refuse_beyond:
            raise AttemptFailed(f"x = {x[0]:.3f} is beyond the material's range")
        r = np.arctan(x)
        return Iterate(x, mu, r, float(abs(r[0])), True, True, data=x)

    def step_limit(x, dx):
        from fem.discretisation import largest_step

        return largest_step((x - x_committed).reshape(1, 1, 1), dx.reshape(1, 1, 1), radius)

    return NewtonSystem(
        residual=residual,
        tangent=lambda it: 1.0 / (1.0 + it.x[0] ** 2),
        correction=lambda K, it: (-it.r / K, it.multipliers),
        step_limit=None if radius is None else step_limit,
    )


def test_a_trust_region_turns_an_overshooting_newton_step_into_a_converging_one():
    settings = NewtonSettings(residual_tolerance=1e-12, criterion="residual", max_iterations=20)
    start = (np.array([1.5]), np.zeros(0))
    with pytest.raises(AttemptFailed, match="beyond the material's range"):  # companion: no trust region
        newton(_arctan_system(1.5, 2.0, None), settings, *start)
    result = newton(_arctan_system(1.5, 2.0, 1.6), settings, *start)
    assert result.outcome is Outcome.CONVERGED and abs(result.iterate.x[0]) < 1e-12


def test_the_residual_line_search_halves_to_a_decrease_and_never_returns_an_untested_length():
    from fem.newton import residual_line_search

    settings = NewtonSettings(line_search=True, line_search_rule="residual", line_search_max=4)
    system = _arctan_system(1.5, 10.0, None)
    x, mu = np.array([1.5]), np.zeros(0)
    r0 = float(np.arctan(1.5))
    dx = np.array([-r0 * (1 + 1.5**2)])  # Newton's full step overshoots to -1.69, |atan| 1.04 > 0.98
    assert residual_line_search(system, settings, x, mu, dx, mu, r0) == 0.5  # lands at -0.097
    # No tested length decreases the residual (a direction away from the root): the best tested one.
    assert residual_line_search(system, settings, x, mu, -dx, mu, r0) == 0.125


def test_line_search_rule_is_validated():
    with pytest.raises(ValueError, match="line_search_rule must be one of"):
        NewtonSettings(line_search_rule="armijo")
