"""The prepared REV, exact imposed F, determinism, states, errors, inspection (100 discs)."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from yade_rev import (
    DeformationError,
    QuasiStatic,
    Rev,
    RevSpec,
    RevState,
    StateError,
    omega,
    scene,
    yade,
    yade_threads,
)
from yade_rev.scene import engine_names, engines_for


def test_one_thread_by_default():
    assert yade_threads() == 1


def test_consolidated_pressure_isotropy_and_kappa(rev100, spec100):
    rep = rev100.report
    s0 = spec100.sigma0
    assert rep.pressure == pytest.approx(s0, rel=1e-2)
    assert np.max(np.abs(rep.sigma + s0 * np.eye(2))) < 0.02 * s0  # shear component included
    assert rep.isotropy_error < 0.02
    assert 0.1 < rep.porosity < 0.2 and rep.void_ratio == pytest.approx(rep.porosity / (1 - rep.porosity))
    assert 3.5 < rep.coordination < 4.5
    assert rep.unbalanced < 1e-3
    rev100.restore(rev100.reference)
    kns = {i.phys.kn for i in omega().interactions if i.isReal}
    assert kns == {spec100.kappa * s0}
    np.testing.assert_array_equal(rev100.reference.F, np.eye(2))
    np.testing.assert_allclose(rev100.reference.P, rev100.reference.cauchy)


def test_stress_is_get_stress_times_lz_and_the_contact_sum(rev100):
    rev100.restore(rev100.reference)
    raw = scene.from_matrix3(yade().utils.getStress()) * omega().cell.hSize[2, 2]
    c = rev100.contacts()
    love = c.stress(scene.cell_area())
    np.testing.assert_allclose(love, raw, rtol=0, atol=1e-12 * np.abs(raw).max())
    np.testing.assert_allclose(rev100.cauchy_stress(), 0.5 * (raw + raw.T), rtol=1e-15, atol=1e-9)


def test_engine_list_of_the_prepared_sample(rev100):
    rev100.restore(rev100.reference)
    assert rev100.engine_names() == engine_names(engines_for(rev100.spec))
    newton = omega().engines[-1]
    assert tuple(newton.gravity) == (0, 0, 0) and newton.damping == 0.0


BASE = ["ForceResetter", "InsertionSortCollider", "Bo1_Sphere_Aabb", "InteractionLoop"]


@pytest.mark.parametrize(
    ("effects", "functors"),
    [
        (
            ("friction", "normal_damping"),
            [
                "Ig2_Sphere_Sphere_ScGeom",
                "Ip2_FrictViscoMat_FrictViscoMat_FrictViscoPhys",
                "Law2_ScGeom_FrictViscoPhys_CundallStrackVisco",
            ],
        ),
        (
            ("normal_damping",),
            [
                "Ig2_Sphere_Sphere_ScGeom",
                "Ip2_FrictViscoMat_FrictViscoMat_FrictViscoPhys",
                "Law2_ScGeom_FrictViscoPhys_CundallStrackVisco",
            ],
        ),
        (
            ("friction",),
            [
                "Ig2_Sphere_Sphere_ScGeom",
                "Ip2_FrictMat_FrictMat_FrictPhys",
                "Law2_ScGeom_FrictPhys_CundallStrack",
            ],
        ),
        (
            (),
            [
                "Ig2_Sphere_Sphere_ScGeom",
                "Ip2_FrictMat_FrictMat_FrictPhys",
                "Law2_ScGeom_FrictPhys_CundallStrack",
            ],
        ),
        (
            ("friction", "rolling_resistance"),
            [
                "Ig2_Sphere_Sphere_ScGeom6D",
                "Ip2_CohFrictMat_CohFrictMat_CohFrictPhys",
                "Law2_ScGeom6D_CohFrictPhys_CohesionMoment",
            ],
        ),
        (
            ("friction", "cohesion"),
            [
                "Ig2_Sphere_Sphere_ScGeom6D",
                "Ip2_CohFrictMat_CohFrictMat_CohFrictPhys",
                "Law2_ScGeom6D_CohFrictPhys_CohesionMoment",
            ],
        ),
    ],
)
def test_engine_list_per_effect_set(effects, functors):
    spec = RevSpec(n_discs=50, effects=effects)
    engines = engines_for(spec)
    assert engine_names(engines) == [*BASE, *functors, "NewtonIntegrator"]
    assert all(tuple(e.gravity) == (0, 0, 0) for e in engines if type(e).__name__ == "NewtonIntegrator")
    assert spec.mu == (spec.friction if "friction" in effects else 0.0)


def test_deform_hits_the_target_F(rev100, dF_shear):
    result, state = rev100.advance(rev100.reference, dF_shear)
    target = np.eye(2) + dF_shear
    assert np.max(np.abs(result.F - target)) <= 1e-12 * np.max(np.abs(target))
    np.testing.assert_array_equal(state.F, result.F)
    np.testing.assert_allclose(result.P, np.linalg.det(result.F) * result.cauchy @ np.linalg.inv(result.F).T)
    assert result.dem_steps == rev100.spec.quasi_static.n_steps(target) + 1
    assert result.relax_steps >= rev100.spec.quasi_static.min_relax_steps
    assert result.step_time < result.wall_time and result.restore_time > 0 and result.save_time > 0
    # compression in y stiffens sigma_yy, the shear gives sigma_xy of the sign of the shear strain
    assert result.cauchy[1, 1] < rev100.reference.cauchy[1, 1] and result.cauchy[0, 1] > 0
    # a second increment from the new state lands on its own target too
    dF2 = np.array([[1e-4, -2e-4], [0.0, -5e-4]])
    r2, _ = rev100.advance(state, dF2, keep_state=False)
    assert np.max(np.abs(r2.F - (target + dF2))) <= 1e-12


def test_two_restores_give_bitwise_equal_stress(rev100, dF_shear):
    r1, s1 = rev100.advance(rev100.reference, dF_shear)
    r2, s2 = rev100.advance(rev100.reference, dF_shear)
    assert np.array_equal(r1.cauchy, r2.cauchy) and np.array_equal(r1.F, r2.F)
    # The saved states differ in their bytes (YADE stores its wall-clock Scene.speed), so compare what
    # they hold: restored, both give the same discs and contacts to the bit.
    held = []
    for state in (s1, s2):
        rev100.restore(state)
        centres, _ = rev100.discs()
        c = rev100.contacts()
        held.append((centres, c.ids, c.force, c.branch, rev100.cauchy_stress()))
    for name, a, b in zip(("centres", "contact ids", "forces", "branches", "stress"), *held, strict=True):
        assert a.shape == b.shape and np.array_equal(a, b), f"the two states hold different {name}"
    assert len(held[0][1]) > 0
    # a bytes round trip follows the same trajectory
    s3 = RevState.from_bytes(s1.to_bytes())
    a, _ = rev100.advance(s1, -0.5 * dF_shear, keep_state=False, n_steps=300)
    b, _ = rev100.advance(s3, -0.5 * dF_shear, keep_state=False, n_steps=300)
    assert np.array_equal(a.cauchy, b.cauchy) and a.dem_steps == 301


def test_many_states_do_not_interfere(rev100):
    ref = rev100.reference
    incs = {
        "compress": np.diag([0.0, -1e-3]),
        "extend": np.diag([5e-4, 0.0]),
        "shear": np.array([[0.0, 1e-3], [0.0, 0.0]]),
    }
    qs = QuasiStatic(steps_per_strain=3e5)
    states = {k: rev100.advance(ref, d, quasi_static=qs)[1] for k, d in incs.items()}
    nxt = np.diag([0.0, -2e-4])
    alone = rev100.advance(states["compress"], nxt, keep_state=False, quasi_static=qs)[0].cauchy
    # interleave the others, in a different order, then repeat
    for k in ("shear", "extend", "compress", "shear"):
        rev100.advance(states[k], nxt, quasi_static=qs)
    again = rev100.advance(states["compress"], nxt, keep_state=False, quasi_static=qs)[0].cauchy
    assert np.array_equal(alone, again)
    assert not np.allclose(states["compress"].cauchy, states["extend"].cauchy)
    for k, d in incs.items():
        assert np.allclose(states[k].F, np.eye(2) + d, atol=1e-14)


def test_state_pickles_and_round_trips(rev100, tmp_path):
    s = rev100.reference
    for other in (
        pickle.loads(pickle.dumps(s)),
        RevState.from_bytes(s.to_bytes()),
        RevState.load(s.save(tmp_path / "s.state")),
    ):
        assert other.payload == s.payload and other.spec_key == s.spec_key
        np.testing.assert_array_equal(other.cauchy, s.cauchy)
        np.testing.assert_array_equal(other.F, s.F)
    with pytest.raises(ValueError):
        s.F[0, 0] = 2.0  # frozen arrays


def test_cache_is_reused(rev100, cache_dir, spec100):
    # Whichever test of the session prepared the 100-disc sample first (rev100 or another fixture of the same
    # spec and cache), a new REV of that spec finds it and does not prepare it again.
    again = Rev(spec100, cache_dir=cache_dir)
    assert again.report.from_cache
    assert again.reference.payload == rev100.reference.payload
    assert again.report.porosity == rev100.report.porosity


# -- bad input -----------------------------------------------------------------------------------
def test_increment_that_inverts_the_cell_is_refused_before_any_step(rev100):
    rev100.restore(rev100.reference)
    it = omega().iter
    with pytest.raises(DeformationError, match=r"det F = .*expected det F > 0"):
        rev100.deform(np.array([[-1.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(DeformationError, match=r"expected a \(2, 2\) array"):
        rev100.deform(np.zeros(3))
    with pytest.raises(DeformationError, match="finite"):
        rev100.deform(np.array([[np.nan, 0], [0, 0]]))
    assert omega().iter == it


def test_corrupt_foreign_and_mismatched_states(rev100, tmp_path):
    data = rev100.reference.to_bytes()
    bad = bytearray(data)
    bad[len(bad) // 2] ^= 0xFF
    with pytest.raises(StateError, match="checksum"):
        RevState.from_bytes(bytes(bad))
    with pytest.raises(StateError, match="truncated"):
        RevState.from_bytes(data[:-10])
    foreign = tmp_path / "foreign.state"
    foreign.write_bytes(b"<?xml version='1.0'?><yade/>")
    with pytest.raises(StateError, match="not a yade_rev state"):
        RevState.load(foreign)
    with pytest.raises(StateError, match="cannot read"):
        RevState.load(tmp_path / "missing.state")
    other = Rev(RevSpec(n_discs=50, seed=3))  # never prepared: only its key is needed
    with pytest.raises(StateError, match="cannot be restored into a Rev of spec"):
        other.restore(rev100.reference)


def test_a_failed_save_leaves_nothing_half_written(rev100, tmp_path, monkeypatch):
    target = tmp_path / "s.state"

    def boom(*_args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        rev100.reference.save(target)
    assert list(tmp_path.iterdir()) == []


# -- inspection --------------------------------------------------------------------------------------
def test_inspection_outputs(rev100, tmp_path):
    rev100.restore(rev100.reference)
    fab = rev100.fabric_tensor()
    assert fab.shape == (2, 2) and np.trace(fab) == pytest.approx(1.0) and np.allclose(fab, fab.T)
    assert np.max(np.abs(fab - 0.5 * np.eye(2))) < 0.1  # isotropic consolidation
    assert rev100.void_ratio() == pytest.approx(rev100.report.void_ratio)
    assert rev100.coordination_number() == pytest.approx(rev100.report.coordination)
    c = rev100.contacts()
    m = len(c)
    assert c.ids.shape == (m, 2) and c.branch.shape == (m, 2) and c.shear_force.shape == (m, 2)
    assert np.all(c.normal_force > 0) and np.all(c.overlap > 0)
    r = rev100.discs()[1]
    sums = r[c.ids[:, 0]] + r[c.ids[:, 1]] - c.overlap
    np.testing.assert_allclose(np.linalg.norm(c.branch, axis=1), sums, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(c.shear_force, axis=1) <= 0.5 * c.normal_force * (1 + 1e-9), True)
    png = rev100.plot_force_chains(tmp_path / "chains.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_rolling_resistance_sample_prepares_with_exact_kn(cache_dir):
    spec = RevSpec(
        n_discs=50,
        effects=("friction", "rolling_resistance"),
        rolling_stiffness=1.0,
        rolling_friction=0.1,
        numerical_damping=0.1,
    )
    rev = Rev(spec, cache_dir=cache_dir)
    assert rev.report.pressure == pytest.approx(spec.sigma0, rel=1e-2) and rev.report.isotropy_error < 0.02
    rev.restore(rev.reference)
    kn = np.array([i.phys.kn for i in omega().interactions if i.isReal])
    np.testing.assert_allclose(kn, spec.k_n, rtol=1e-12)  # young = k_n / R per disc
    assert "Law2_ScGeom6D_CohFrictPhys_CohesionMoment" in rev.engine_names()
