"""The line searches of fem.newton against the cases they must get right: a tangent more than twice too
stiff (the root lies beyond the full step), a step away from the root, and a trust region that binds."""

from __future__ import annotations

import numpy as np
import pytest

from fem.discretisation import largest_step
from fem.errors import AttemptFailed
from fem.newton import Iterate, NewtonSystem, line_search, newton
from fem.settings import NewtonSettings

RULES = ("energy", "residual")


def _linear_system(target: float, stiffness: float, radius: float | None, seen: list[float]) -> NewtonSystem:
    """r(x) = x - target from x = 0 with an operator ``stiffness`` (1: exact); every evaluated x is appended
    to ``seen``; ``radius`` bounds |x - 0| as fem's trust region bounds F - F_committed."""

    def residual(x, mu, tangent):
        seen.append(float(x[0]))
        r = x - target
        return Iterate(x, mu, r, float(abs(r[0])), True, True)

    def step_limit(x, dx):
        return largest_step(x.reshape(1, 1, 1), dx.reshape(1, 1, 1), radius)

    return NewtonSystem(
        residual=residual,
        tangent=lambda it: stiffness,
        correction=lambda K, it: (-it.r / K, it.multipliers),
        step_limit=None if radius is None else step_limit,
    )


@pytest.mark.parametrize("stiffness", [2.5, 4.0, 10.0])
def test_the_energy_line_search_goes_towards_a_root_beyond_the_full_step(stiffness):
    # A tangent `stiffness` x too stiff: the full step covers 1/stiffness of the way, g(s) = g0 (1 - s / stiffness).
    settings = NewtonSettings(line_search=True, line_search_rule="energy", line_search_max=6)
    seen: list[float] = []
    system = _linear_system(1.0, stiffness, None, seen)
    x, mu = np.zeros(1), np.zeros(0)
    dx = np.array([1.0 / stiffness])
    g0 = float(dx @ (x - 1.0))
    s = line_search(system, settings, x, mu, dx, mu, g0)
    # The longest step it may take (no trust region: the full one), and a tested one.
    assert s == 1.0
    assert s * dx[0] in seen


def test_the_energy_line_search_returns_a_tested_length():
    settings = NewtonSettings(line_search=True, line_search_rule="energy", line_search_max=3)
    seen: list[float] = []
    system = _linear_system(1.0, 1.0, None, seen)
    x, mu = np.zeros(1), np.zeros(0)
    dx = np.array([-1.0])  # away from the root: no tested length is acceptable
    s = line_search(system, settings, x, mu, dx, mu, float(dx @ (x - 1.0)))
    assert s * dx[0] in seen


@pytest.mark.parametrize("rule", RULES)
def test_no_line_search_trial_leaves_the_trust_region(rule):
    # The root x = 2 lies outside the radius 0.5; the exact tangent's full step lands on it and any line search
    # would accept it. The trust region must stop every trial at the radius.
    settings = NewtonSettings(line_search=True, line_search_rule=rule, criterion="residual", max_iterations=5)
    seen: list[float] = []
    with pytest.raises(AttemptFailed, match="trust region"):
        newton(_linear_system(2.0, 1.0, 0.5, seen), settings, np.zeros(1), np.zeros(0))
    assert max(seen) == pytest.approx(0.5)
    assert max(seen) <= 0.5 * (1 + 1e-9)


@pytest.mark.parametrize("rule", RULES)
def test_a_line_search_inside_the_trust_region_converges(rule):
    settings = NewtonSettings(line_search=True, line_search_rule=rule, criterion="residual", residual_tolerance=1e-12)
    seen: list[float] = []
    result = newton(_linear_system(0.3, 1.0, 0.5, seen), settings, np.zeros(1), np.zeros(0))
    assert result.iterate.x[0] == pytest.approx(0.3)
    assert max(seen) <= 0.5
