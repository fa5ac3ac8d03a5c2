"""Convergence that knows the material's noise: the assembled noise floor, an iterate
converged at its measured floor, and a stalled attempt that may keep its best iterate only near the floor."""

from __future__ import annotations

import numpy as np
import pytest

from fem.acceptance import FloorAcceptance
from fem.assembly import Assembler
from fem.errors import AttemptFailed
from fem.mesh import rectangle
from fem.newton import Iterate, NewtonSystem, Outcome, at_measured_floor, floor_limit, newton
from fem.settings import NewtonSettings


def test_force_noise_is_the_quadrature_sum_of_each_gauss_points_contribution():
    mesh = rectangle(1.0, 2.0, 2, 3, "Q8")
    assembler = Assembler(mesh)
    rng = np.random.default_rng(3)
    noise = rng.uniform(0.0, 1.0, (mesh.n_gauss_points, 2, 2))
    squares = np.zeros(assembler.n_dofs)
    for g in range(mesh.n_gauss_points):  # one Gauss point's error at a time, one component at a time
        for i in range(2):
            for J in range(2):
                one = np.zeros_like(noise)
                one[g, i, J] = noise[g, i, J]
                squares += assembler.internal_force(one) ** 2
    assert np.allclose(assembler.force_noise(noise), np.sqrt(squares), rtol=1e-12, atol=0.0)


def test_floor_limit_is_the_multiple_capped_by_acceptable_residual():
    assert floor_limit(None, 2e-2, 1e-3) == 0.0  # no floor_multiple: nothing is accepted on a floor
    assert floor_limit(3.0, 2e-2, 1e-3) == pytest.approx(3e-3)
    assert floor_limit(3.0, 2e-2, 1e-2) == 2e-2  # the cap guards against a garbage floor
    assert floor_limit(3.0, None, 1e-2) == pytest.approx(3e-2)


def _noisy_system(floor: float):
    """x = 2 with a residual that never falls below 0.05 (a material whose stress moves by that much):
    r = (x - 2) + 0.05 sign; the material reports a measured floor ``floor`` at every iterate."""

    def residual(x, mu, tangent):
        r = (x - 2.0) + 0.05 * np.sign(np.sin(40.0 * x))
        return Iterate(x, mu, r, float(abs(r[0])), True, True, data=x, floor=floor)

    return NewtonSystem(residual, lambda it: 1.0, lambda K, it: (-(it.x - 2.0) / K * 0.5, it.multipliers))


def test_an_iterate_at_its_measured_floor_converges_there_and_its_companion_does_not():
    settings = NewtonSettings(residual_tolerance=1e-3, criterion="residual", max_iterations=30, floor_multiple=3.0)
    result = newton(_noisy_system(0.02), settings, np.array([3.0]), np.zeros(0))
    assert result.outcome is Outcome.MEASURED_FLOOR
    assert result.iterate.residual <= 3.0 * 0.02 and result.iterate.floor == 0.02
    # Companion: the same material without floor_multiple runs to max_iterations and fails.
    plain = NewtonSettings(residual_tolerance=1e-3, criterion="residual", max_iterations=30)
    with pytest.raises(AttemptFailed, match="no convergence"):
        newton(_noisy_system(0.02), plain, np.array([3.0]), np.zeros(0))
    # A floor far below the residual is no excuse: it is not accepted either.
    with pytest.raises(AttemptFailed, match="no convergence"):
        newton(_noisy_system(1e-4), settings, np.array([3.0]), np.zeros(0))


def test_the_correction_size_test_refuses_an_iterate_still_moving():
    settings = NewtonSettings(residual_tolerance=1e-3, floor_multiple=3.0, floor_correction=0.1)
    iterate = Iterate(np.zeros(1), np.zeros(0), np.zeros(1), 0.05, True, False, floor=0.02)
    assert at_measured_floor(settings, iterate, correction=0.05, change=1.0)
    assert not at_measured_floor(settings, iterate, correction=0.5, change=1.0)  # still moving
    iterate.constraints_ok = False
    assert not at_measured_floor(settings, iterate, correction=0.05, change=1.0)


def test_a_stalled_best_iterate_is_kept_only_near_its_measured_floor():
    def observe(policy, residuals, floor):
        policy.reset()
        for k, r in enumerate(residuals):
            it = Iterate(np.full(1, float(k)), np.zeros(0), np.zeros(1), r, True, False, floor=floor)
            policy.observe(k, it, residuals[:k], [np.nan] * k)
        return policy.fallback()

    stalled = [5e-2, 1.3e-2, 1.25e-2, 1.24e-2]
    assert observe(FloorAcceptance(2e-2, 2), stalled, 1e-3).residual == 1.24e-2  # fixed cap: kept
    assert observe(FloorAcceptance(2e-2, 2, floor_multiple=3.0), stalled, 1e-3) is None  # 1.24e-2 > 3e-3: cut
    assert observe(FloorAcceptance(2e-2, 2, floor_multiple=3.0), stalled, 5e-3).residual == 1.24e-2


def test_floor_acceptance_keeps_a_stalled_best_above_the_fixed_cap_only_on_a_large_measured_floor():
    def kept(policy, floor, residuals=(2e-1, 4.3e-2, 4.2e-2, 4.1e-2)):  # step 196 of the rough run (section 10)
        policy.reset()
        for k, r in enumerate(residuals):
            it = Iterate(np.full(1, float(k)), np.zeros(0), np.zeros(1), r, True, False, floor=floor)
            policy.observe(k, it, list(residuals[:k]), [np.nan] * k)
        return policy.fallback()

    assert kept(FloorAcceptance(2e-2, 2), 2e-2) is None  # the fixed cap alone: cut
    assert kept(FloorAcceptance(2e-2, 2, floor_acceptance=3.0), 1e-2) is None  # 4.1e-2 > 3 x 1e-2: cut
    assert kept(FloorAcceptance(2e-2, 2, floor_acceptance=3.0), 2e-2).residual == 4.1e-2  # <= 6e-2: kept
    guarded = FloorAcceptance(2e-2, 2, floor_acceptance=3.0, floor_acceptance_cap=4e-2)
    assert kept(guarded, 2e-2) is None  # the guard: a huge floor never keeps more than the cap
    # Below acceptable_residual: kept as without floor_acceptance, whatever the floor.
    small = (5e-2, 1.3e-2, 1.25e-2, 1.24e-2)
    assert kept(FloorAcceptance(2e-2, 2, floor_acceptance=3.0), 0.0, small).residual == 1.24e-2


def test_floor_settings_are_validated():
    with pytest.raises(Exception, match="floor_multiple"):
        NewtonSettings(floor_multiple=0.0)
    with pytest.raises(Exception, match="floor_acceptance must"):
        NewtonSettings(floor_acceptance=-1.0)
    with pytest.raises(Exception, match="floor_acceptance_cap"):
        NewtonSettings(floor_acceptance_cap=float("inf"))
    with pytest.raises(Exception, match="floor_correction"):
        NewtonSettings(floor_correction=float("nan"))


class _NoisyNeoHookean:
    """A NeoHookean whose stress the material says is uncertain by ``noise`` (every component)."""

    def __init__(self, noise, n_gp):
        from fem.materials import NeoHookean

        self.inner, self.noise, self.n_gp = NeoHookean(1.0, 2.0), noise, n_gp

    def evaluate(self, F, tangent=True):
        return self.inner.evaluate(F, tangent)

    def commit(self):
        self.inner.commit()

    def revert(self):
        self.inner.revert()

    def stress_noise(self):
        return np.full((self.n_gp, 2, 2), self.noise) if np.ndim(self.noise) == 0 else self.noise


def _compression(material):
    from fem.boundary import Dirichlet
    from fem.discretisation import Discretisation
    from fem.solver import Problem

    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    conditions = (Dirichlet("bottom", 1, 0.0), Dirichlet("left", 0, 0.0), Dirichlet("top", 1, -0.05))
    return Discretisation(Problem(mesh, material, conditions)), mesh


def test_the_discretisation_turns_a_materials_noise_into_the_iterates_floor():
    from fem.errors import MaterialError

    disc, mesh = _compression(_NoisyNeoHookean(1e-3, 16))
    u = np.zeros(2 * mesh.n_nodes)
    u[1::2] = -0.01 * mesh.nodes[:, 1]
    noisy = disc.residual(u, np.zeros(len(disc.bc.C.toarray())), 1.0, False)
    doubled = _compression(_NoisyNeoHookean(2e-3, 16))[0].residual(u, np.zeros(len(disc.bc.C.toarray())), 1.0, False)
    assert noisy.floor > 0 and doubled.floor == pytest.approx(2 * noisy.floor, rel=1e-12)  # linear in the noise
    assert noisy.residual == doubled.residual  # the noise changes nothing else
    broken = _compression(_NoisyNeoHookean(np.zeros((3, 2, 2)), 16))[0]
    with pytest.raises(MaterialError, match="stress noise"):
        broken.residual(u, np.zeros(len(disc.bc.C.toarray())), 1.0, False)
