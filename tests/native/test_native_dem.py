"""The native DEM against closed forms and conservation laws (no YADE involved)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from yade_rev.native import ContactModel, NativeDem, Sample, neighbours

R = 5e-4
RHO = 2600.0
K_N = 1e8
MASS = RHO * math.pi * R**2
ZERO = np.zeros((2, 2))


def model(dt_fraction=0.01, **kw) -> ContactModel:
    values = dict(k_n=K_N, k_t=K_N, mu=0.5, damping_ratio=0.0, dt=dt_fraction * 2 * math.sqrt(MASS / K_N), skin=0.2 * R)
    values.update(kw)
    return ContactModel(**values)


def discs(x, w, h, *, mass=MASS, radius=R, **kw) -> Sample:
    x = np.asarray(x, dtype=float)
    n = len(x)
    m = np.broadcast_to(np.asarray(mass, dtype=float), (n,)).copy()
    r = np.broadcast_to(np.asarray(radius, dtype=float), (n,)).copy()
    return Sample(
        x=x,
        w=np.asarray(w, dtype=float),
        omega=np.zeros(n),
        theta=np.zeros(n),
        radius=r,
        mass=m,
        inertia=0.5 * m * r**2,
        h=np.asarray(h, dtype=float),
        **kw,
    )


def random_gas(n=60, seed=3, packing=0.7):
    """Polydisperse discs with overlaps and random velocities in a square periodic cell."""
    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.5 * R, R, n)
    side = math.sqrt(np.sum(math.pi * radius**2) / packing)
    x = rng.uniform(0, side, (n, 2))
    w = rng.normal(0, 1e-2, (n, 2))
    mass = RHO * math.pi * radius**2
    return discs(x, w, np.eye(2) * side, mass=mass, radius=radius)


@pytest.mark.parametrize(("zeta", "rel"), [(0.0, 1e-4), (0.1, 5e-3), (0.3, 1e-2), (0.7, 3e-2)])
def test_two_disc_impact_is_the_damped_oscillator(zeta, rel):
    """Restitution exp(-zeta pi / sqrt(1 - zeta^2)) and contact time pi / omega_d (m_eff = m / 2).

    The rebound velocity is read one step after the overlap closes, where it still changes by about
    2 zeta omega dt relative to its small value: the tolerance grows with zeta.
    """
    m = model(damping_ratio=zeta)
    v0 = 1e-2
    s = discs([[5 * R, 5 * R], [7 * R + 1e-12, 5 * R]], [[v0 / 2, 0], [-v0 / 2, 0]], np.eye(2) * 20 * R)
    dem = NativeDem(s, m)
    omega0 = math.sqrt(K_N / (MASS / 2))
    omega_d = omega0 * math.sqrt(1 - zeta**2)
    touching, v_rel = [], []
    for _ in range(int(1.5 * math.pi / omega_d / m.dt)):
        dem.step(ZERO)
        touching.append(bool(dem.forces.touching.any()))
        v_rel.append(dem.w[1, 0] - dem.w[0, 0])
    steps = np.nonzero(touching)[0]
    assert steps[-1] < len(touching) - 1, "the discs did not separate"
    # The contact time, to within one step (about 1 % of it here).
    assert (steps[-1] - steps[0] + 1) * m.dt == pytest.approx(math.pi / omega_d, abs=1.5 * m.dt)
    restitution = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert v_rel[steps[-1] + 1] / v0 == pytest.approx(restitution, rel=rel, abs=1e-4)
    # Momentum: exact to round-off (equal and opposite contact forces).
    assert np.abs(dem.momentum()).max() < 1e-12 * MASS * v0


def test_sliding_contact_grows_as_kt_u_then_saturates_at_mu_fn():
    """Two (practically immovable) heavy discs, one sliding along the contact plane at constant speed."""
    heavy = 1e9 * MASS
    delta = 1e-6
    v = 0.5  # slip after about 110 steps
    m = model()
    s = discs([[5 * R, 5 * R], [7 * R - delta, 5 * R]], [[0, 0], [0, v]], np.eye(2) * 20 * R, mass=heavy)
    dem = NativeDem(s, m)
    ft, fn = [], []
    for _ in range(400):
        dem.step(ZERO)
        ft.append(dem.forces.ft[0])
        fn.append(dem.forces.fn_elastic[0])
    ft, fn = np.abs(ft), np.array(fn)
    u = v * m.dt * np.arange(1, len(ft) + 1)
    elastic = ft < 0.999 * m.mu * fn
    assert 10 < elastic.sum() < len(ft) - 10
    # The normal turns by u / (2R) as the disc slides (cos of it within 1e-4 of 1 while elastic).
    np.testing.assert_allclose(ft[elastic], m.k_t * u[elastic], rtol=1e-4)
    np.testing.assert_allclose(ft[~elastic], m.mu * fn[~elastic], rtol=1e-12)
    np.testing.assert_allclose(fn, K_N * (2 * R - np.hypot(2 * R - delta, u)), rtol=1e-6)
    assert dem.dissipated_friction > 0


def test_momentum_is_conserved_without_damping():
    dem = NativeDem(random_gas(), model(dt_fraction=0.05))
    p0 = dem.momentum()
    scale = float(np.sum(dem.mass * np.linalg.norm(dem.w, axis=1)))
    for _ in range(300):
        dem.step(ZERO)
    assert np.count_nonzero(dem.forces.touching) > 20
    assert np.abs(dem.momentum() - p0).max() < 1e-12 * scale


def test_energy_is_conserved_without_damping_or_friction():
    dem = NativeDem(random_gas(), model(dt_fraction=0.02, mu=0.0))
    e0 = dem.kinetic_energy() + dem.elastic_energy()
    energies = []
    for _ in range(500):
        dem.step(ZERO)
        energies.append(dem.kinetic_energy() + dem.elastic_energy())
    assert dem.dissipated_friction == 0 and dem.dissipated_viscous == 0
    assert np.abs(np.array(energies) - e0).max() < 1e-3 * e0


def test_energy_bookkeeping_with_damping_friction_and_a_deforming_cell():
    """kinetic + elastic + dissipated - work of the cell stays at its initial value."""
    dem = NativeDem(random_gas(packing=0.8), model(dt_fraction=0.02, damping_ratio=0.3))
    e0 = dem.kinetic_energy() + dem.elastic_energy()
    L = np.array([[-200.0, 100.0], [50.0, 100.0]])  # compression, dilation and shear: strains of 1e-2
    for _ in range(600):
        dem.step(L)
    assert dem.dissipated_viscous > 0.1 * e0 and dem.dissipated_friction > 0.01 * e0
    assert abs(dem.boundary_work) > 1e-3 * e0
    balance = dem.kinetic_energy() + dem.elastic_energy() + dem.dissipated_viscous + dem.dissipated_friction
    exchanged = dem.dissipated_viscous + dem.dissipated_friction + abs(dem.boundary_work)
    assert balance - dem.boundary_work == pytest.approx(e0, abs=1e-3 * exchanged)


def test_a_contact_keeps_its_history_across_the_sheared_boundary():
    """A vertical contact straddling the top boundary of a sheared cell, drifting across the side one.

    The heavy discs move affinely with the cell plus a common drift in x: the shear turns into a
    tangential displacement gamma_dot d_y per unit time at the contact, so f_t = k_t gamma_dot d_y t,
    whatever wrapping and rebuilding happen on the way.
    """
    heavy = 1e9 * MASS
    side = 10 * R
    delta = 1e-2 * R
    m = model(mu=10.0, skin=0.05 * R)
    drift = 4 * R / (2000 * m.dt)
    x = [[side - 0.5 * R, side - 0.5 * R], [side - 0.5 * R, 1.5 * R - delta]]
    s = discs(x, [[drift, 0], [drift, 0]], np.eye(2) * side, mass=heavy)
    dem = NativeDem(s, m)
    assert dem.k.tolist() == [[0, 1]]
    gamma_dot = 1e-3 / (2000 * m.dt)
    L = np.array([[0.0, gamma_dot], [0.0, 0.0]])
    ft = []
    for _ in range(2000):
        dem.step(L)
        ft.append(dem.forces.ft[dem.forces.touching])
    assert dem.rebuilds > 3 and all(len(f) == 1 for f in ft)
    assert dem.x[0, 0] < side  # wrapped across the side boundary
    t = m.dt * np.arange(1, 2001)
    d_y = 2 * R - delta
    np.testing.assert_allclose(np.concatenate(ft), K_N * gamma_dot * d_y * t, rtol=2e-3)


def test_neighbour_list_finds_the_minimum_image_in_a_strongly_sheared_cell():
    rng = np.random.default_rng(1)
    n, side = 80, 12 * R
    h = np.array([[side, 0.7 * side], [0.1 * side, side]])
    s = rng.uniform(0, 1, (n, 2))
    x = s @ h.T
    radius = rng.uniform(0.5 * R, R, n)
    skin = 0.3 * R
    i, j, k = neighbours.build(x, radius, h, skin)
    brute = set()
    for a, b in itertools.combinations(range(n), 2):
        for ka, kb in itertools.product(range(-2, 3), repeat=2):
            d = x[b] + h @ np.array([ka, kb]) - x[a]
            if np.linalg.norm(d) - radius[a] - radius[b] < skin:
                brute.add((a, b, ka, kb))
    assert {(a, b, *kk) for a, b, kk in zip(i.tolist(), j.tolist(), k.tolist(), strict=True)} == brute
    assert len(brute) > 50


def test_sample_bytes_round_trip_and_are_deterministic():
    dem = NativeDem(random_gas(), model())
    for _ in range(50):
        dem.step(ZERO)
    sample = dem.sample()
    data = sample.to_bytes()
    again = Sample.from_bytes(data)
    assert again.to_bytes() == data
    for name in ("x", "w", "ft", "k", "h"):
        np.testing.assert_array_equal(getattr(again, name), getattr(sample, name))
    # Restarting from the sample continues the same contacts (Gear's higher derivatives restart at zero).
    assert np.count_nonzero(NativeDem(again, model()).forces.touching) == np.count_nonzero(dem.forces.touching)
