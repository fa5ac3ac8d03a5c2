"""A tangent held from earlier steps (Material.forget_tangent): the predictor's refresh and the last attempt's retry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import rough_compression

from fem.errors import ConvergenceError
from fem.materials import NeoHookean
from fem.solver import NewtonSettings, Stepping, solve

MU, LAM = 1.0, 2.0
STRAIN, STEPS = 0.04, 4  # 1e-2 of axial strain per step
# A trust region 3x the step's strain: the true tangent's predictor stays inside it, the stale one's leaves it.
SETTINGS = NewtonSettings(residual_tolerance=1e-10, criterion="residual", max_iterations=30, trust_radius=0.03)
STALE_MU = -0.5  # the stale tangent's shear modulus: not elliptic, as the held secant tangent was where
# the lubricated test's Gauss points split apart past its peak


def _stale_tangent(F: np.ndarray) -> np.ndarray:
    """The NeoHookean tangent (n_gp, 2, 2, 2, 2) at F with mu = STALE_MU, which the class refuses: A is
    linear in mu, so it is extrapolated from mu = 1 and 2."""
    one, two = NeoHookean(1.0, LAM).evaluate(F, True)[1], NeoHookean(2.0, LAM).evaluate(F, True)[1]
    return one + (STALE_MU - 1.0) * (two - one)


class HeldTangent:
    """A NeoHookean that, like a DEM material's secant tangent, carries a tangent from one step to the next:
    after every commit it answers with a stale held tangent (_stale_tangent) until ``forget_tangent``
    or a revert drops it."""

    def __init__(self) -> None:
        self.inner = NeoHookean(MU, LAM)
        self.held = False
        self.forgotten = 0

    def evaluate(self, F, tangent=True):
        P, A = self.inner.evaluate(F, tangent)
        return P, (_stale_tangent(F) if tangent and self.held else A)

    def commit(self) -> None:
        self.held = True

    def revert(self) -> None:
        self.held = False

    def forget_tangent(self) -> bool:
        held, self.held = self.held, False
        self.forgotten += held
        return held

    def holds_earlier_tangent(self) -> bool:
        return self.held


def test_a_held_tangent_whose_predictor_leaves_the_trust_region_is_dropped(caplog):
    """From the second step on the held tangent's predictor would leave the trust region: the predictor drops
    it and predicts again with the fresh tangent, so every step asks the material for the same first iterate
    as a material without a held tangent (the plain NeoHookean, which has no forget_tangent): it converges in
    as many iterates to the same state. Companion: without NewtonSettings.refresh_below the solve fails."""
    fresh = NeoHookean(MU, LAM)
    plain = solve(rough_compression(fresh, STRAIN), Stepping(n_steps=STEPS), SETTINGS)

    held = HeldTangent()
    with caplog.at_level("INFO", logger="fem.discretisation"):
        result = solve(rough_compression(held, STRAIN), Stepping(n_steps=STEPS), SETTINGS)
    assert result.state.load_factor == 1.0 and sum(r.cuts for r in result.history) == 0
    assert held.forgotten == STEPS - 1
    assert sum("the held tangent's predictor left the trust region" in r.message for r in caplog.records) == STEPS - 1
    assert [r.iterations for r in result.history] == [r.iterations for r in plain.history]
    np.testing.assert_allclose(result.state.displacement, plain.state.displacement, atol=1e-12)

    # Companion (refresh_below 0: never; no retry either): the stale tangent's predictor, then Newton with it.
    neither = dataclasses.replace(SETTINGS, refresh_below=0.0, retry_fresh_tangent=False)
    with pytest.raises(ConvergenceError):
        solve(rough_compression(HeldTangent(), STRAIN), Stepping(n_steps=STEPS), neither)


def test_a_last_attempt_that_fails_with_a_held_tangent_is_tried_again_with_the_fresh_one(caplog):
    """No cut is left (min_increment is the step): an attempt with the stale held tangent fails, and instead of
    stopping the run the solver tries the same increment once more with the material's fresh tangent, which
    converges; every step after the first does so. Companion: without retry_fresh_tangent the run stops."""
    stepping = Stepping(n_steps=STEPS, min_increment=1.0 / STEPS)
    no_refresh = dataclasses.replace(SETTINGS, refresh_below=0.0)
    with caplog.at_level("WARNING", logger="fem.solver"):
        result = solve(rough_compression(HeldTangent(), STRAIN), stepping, no_refresh)
    assert result.state.load_factor == 1.0 and sum(r.cuts for r in result.history) == 0
    retries = [r for r in caplog.records if "trying it again with the material's fresh tangent" in r.message]
    assert len(retries) == STEPS - 1
    with pytest.raises(ConvergenceError, match="step 2 "):
        never_fresh = dataclasses.replace(no_refresh, retry_fresh_tangent=False)
        solve(rough_compression(HeldTangent(), STRAIN), stepping, never_fresh)


class RemeasuredTangent(HeldTangent):
    """A held tangent as the DEM material's secant one: after a revert the next tangent asked is measured
    afresh (the true one) and held from then on, so a failed attempt always leaves a tangent to forget."""

    def __init__(self) -> None:
        super().__init__()
        self.measured = False

    def evaluate(self, F, tangent=True):
        self.measured = self.measured or tangent
        return super().evaluate(F, tangent)

    def forget_tangent(self) -> bool:
        held, self.measured = super().forget_tangent() or self.measured, False
        return held


def _failed_attempts(caplog, stepping: Stepping, settings: NewtonSettings, held: bool = True) -> tuple[int, int]:
    """(retries, cuts) logged by a solve whose every attempt fails, from a material holding the stale tangent
    as after a committed step (``held``), or none."""
    material = RemeasuredTangent()
    material.held = held
    caplog.clear()
    with caplog.at_level("WARNING", logger="fem.solver"), pytest.raises(ConvergenceError, match="step 1 "):
        solve(rough_compression(material, STRAIN), stepping, settings)
    messages = [r.message for r in caplog.records]
    return (
        sum("trying it again with the material's fresh tangent" in m for m in messages),
        sum("cutting the increment" in m for m in messages),
    )


def test_an_attempt_that_ran_on_the_fresh_tangent_is_not_tried_again(caplog):
    """Every attempt fails (one Newton iterate allowed at 1e-10). Trying again with the fresh tangent an attempt
    that already ran on it would repeat it bit for bit, so the retry is only for an attempt that ran on the
    tangent held from earlier steps: not for the cut attempt after the first one's revert, nor for a first
    attempt whose predictor dropped the held tangent itself, nor for one that started without a held tangent
    (a branched run's first step). Companion: a first attempt that is the last one (no cut allowed) and kept
    the held tangent is tried again."""
    failing = dataclasses.replace(SETTINGS, refresh_below=0.0, max_iterations=1)
    one_cut, no_cut = (
        Stepping(n_steps=STEPS, min_increment=0.5 / STEPS),
        Stepping(n_steps=STEPS, min_increment=1.0 / STEPS),
    )
    assert _failed_attempts(caplog, one_cut, failing) == (0, 2)
    assert _failed_attempts(caplog, no_cut, dataclasses.replace(failing, refresh_below=0.5)) == (0, 1)
    assert _failed_attempts(caplog, no_cut, failing, held=False) == (0, 1)
    assert _failed_attempts(caplog, no_cut, failing) == (1, 1)


def test_refresh_below_is_validated():
    with pytest.raises(ValueError, match=r"refresh_below must be in \[0, 1\], got 1.5"):
        NewtonSettings(refresh_below=1.5)
