"""Two discs, closed forms: f_n = k_n delta, f_t = k_t u_t up to mu f_n, the damped normal oscillator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from yade_rev import RevSpec, omega, scene, yade

R = 5e-4


def two_discs(spec: RevSpec, overlap: float, *, fixed: bool):
    """Two equal discs on x, overlapping by ``overlap``, in a plain (non-periodic) scene."""
    y = yade()
    O = omega()
    O.reset()
    mat = scene.make_material(spec, R, spec.mu)
    O.materials.append(mat)
    ids = []
    for x in (0.0, 2 * R - overlap):
        b = y.utils.sphere(y.Vector3(x, 0, 0), R, material=mat)
        b.state.blockedDOFs = "xyzXYZ" if fixed else "zXY"
        m = spec.density * math.pi * R**2
        b.state.mass = m
        b.state.inertia = y.Vector3(1, 1, 1) * 0.5 * m * R**2
        ids.append(O.bodies.append(b))
    O.engines = scene.engines_for(spec, damping=0.0)
    O.dt = spec.timestep
    return O, ids


def test_normal_force_is_kn_delta_and_kt_exact():
    spec = RevSpec(n_discs=4)
    delta = 1e-6
    O, (a, b) = two_discs(spec, delta, fixed=True)
    O.step()
    i = O.interactions[a, b]
    assert i.phys.kn == spec.k_n and i.phys.ks == spec.k_t
    assert np.linalg.norm(np.array(i.phys.normalForce)) == pytest.approx(spec.k_n * delta, rel=1e-9)
    # force on disc b pushes it away from a (+x)
    assert O.forces.f(b)[0] == pytest.approx(spec.k_n * delta, rel=1e-9)


def test_tangential_force_grows_as_kt_u_then_saturates_at_mu_fn():
    spec = RevSpec(n_discs=4)
    delta = 1e-6
    O, (a, b) = two_discs(spec, delta, fixed=True)
    v = 1e-2  # tangential slide of disc b along y
    O.bodies[b].state.vel = yade().Vector3(0, v, 0)
    f_n = spec.k_n * delta
    u_slip = spec.mu * f_n / spec.k_t
    ft = []
    for _ in range(400):
        O.step()
        ft.append(np.linalg.norm(np.array(O.interactions[a, b].phys.shearForce)))
    ft = np.array(ft)
    u = v * O.dt * np.arange(1, len(ft) + 1)  # the contact exists from the first step
    elastic = u < 0.9 * u_slip
    assert elastic.sum() > 10
    np.testing.assert_allclose(ft[elastic], spec.k_t * u[elastic], rtol=2e-3)
    fn_now = np.linalg.norm(np.array(O.interactions[a, b].phys.normalForce))
    assert ft[-1] == pytest.approx(spec.mu * fn_now, rel=1e-9)


# The rebound velocity is read up to one step after the crossing of delta = 0, where it changes by about
# 2 zeta omega dt per step relative to its (small, for large zeta) value: the tolerance grows with zeta.
@pytest.mark.parametrize(("zeta", "rel"), [(0.1, 1e-2), (0.3, 2e-2), (0.7, 6e-2)])
def test_normal_damping_matches_the_damped_oscillator(zeta, rel):
    """An impact: restitution e = exp(-zeta pi / sqrt(1 - zeta^2)) and contact time pi / omega_d.

    The viscous force is not clipped: at the end of the contact it is tensile (attraction), as in the
    linear spring-dashpot oscillator whose closed form this is.
    """
    spec = RevSpec(n_discs=4, damping_ratio=zeta, timestep_safety=0.01)
    O, (a, b) = two_discs(spec, 1e-12, fixed=False)
    v0 = 1e-2
    O.bodies[a].state.vel = yade().Vector3(v0 / 2, 0, 0)
    O.bodies[b].state.vel = yade().Vector3(-v0 / 2, 0, 0)
    m_eff = spec.density * math.pi * R**2 / 2
    omega = math.sqrt(spec.k_n / m_eff)
    steps, tensile = 0, False
    while True:
        O.step()
        steps += 1
        gap = O.bodies[b].state.pos[0] - O.bodies[a].state.pos[0] - 2 * R
        if O.interactions.has(a, b) and O.interactions[a, b].isReal:
            tensile |= O.forces.f(b)[0] < 0
        if gap > 0:
            break
    v_out = O.bodies[b].state.vel[0] - O.bodies[a].state.vel[0]
    e = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert v_out / v0 == pytest.approx(e, rel=rel)
    t_c = math.pi / (omega * math.sqrt(1 - zeta**2))
    assert steps * O.dt == pytest.approx(t_c, rel=2e-2)
    assert tensile  # the documented viscous attraction just before separation
    assert O.interactions[a, b].phys.cn == pytest.approx(zeta * 2 * math.sqrt(m_eff * spec.k_n), rel=1e-9)
