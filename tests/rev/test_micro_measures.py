"""The micro measures of a 100-disc REV (yade_rev.micro) against a hand computation from YADE's own contacts and
bodies, read here straight from the scene; the native engine's measures of the same sample; the fabric's
anisotropy and direction on tensors whose answer is known."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from yade_rev import make_rev, micro, omega


def _hand_measures(mu: float) -> dict:
    """Every measure of the live scene, computed from YADE's interactions and bodies without yade_rev."""
    O = omega()
    normals, forces, sliding = [], [], []
    for i in O.interactions:
        if not i.isReal:
            continue
        n = np.array([i.geom.normal[0], i.geom.normal[1]])
        fn_vec = np.array([i.phys.normalForce[0], i.phys.normalForce[1]])
        fs = np.array([i.phys.shearForce[0], i.phys.shearForce[1]])
        fn = float(fn_vec @ n)
        if np.linalg.norm(fn_vec + fs) > 0:
            normals.append(n)
        if fn > 0:
            sliding.append(np.linalg.norm(fs) >= mu * fn * (1 - 1e-6))
        forces.append(fn)
    normals = np.array(normals)
    fabric = normals.T @ normals / len(normals)
    values, vectors = np.linalg.eigh(fabric)
    major = vectors[:, 1] * np.sign(vectors[0, 1] or 1.0)
    return {
        "coordination": 2 * len(normals) / len(O.bodies),
        "fabric": fabric,
        "anisotropy": 2 * (values[1] - values[0]),
        "direction": math.degrees(math.atan2(major[1], major[0])),
        "sliding_fraction": float(np.mean(sliding)),
    }


def _rotation_matrices() -> np.ndarray:
    """(n, 2, 2) each disc's in-plane rotation matrix from its orientation quaternion."""
    return np.array(
        [[[b.state.ori.toRotationMatrix()[i, j] for j in range(2)] for i in range(2)] for b in omega().bodies]
    )


def test_the_measures_of_a_sheared_rev_are_the_hand_computed_ones(loading_rev, dF_shear):
    # The shipped cases' protocol (no relaxation): a relaxed state's sliding contacts sit just inside the
    # Coulomb limit (0.999 of it, measured), which the sliding fraction does not count.
    rev100 = loading_rev
    rev100.restore(rev100.reference)
    R0 = _rotation_matrices()
    assert rev100.micro()["rotation"] == 0.0  # the reference is where rotations are counted from
    rev100.advance(rev100.reference, 3 * dF_shear, keep_state=False)
    measured = rev100.micro()
    hand = _hand_measures(rev100.spec.mu)
    fields = micro.fields(np.array([measured]))
    assert measured["void_ratio"] == pytest.approx(rev100.void_ratio(), rel=1e-15)
    assert measured["coordination"] == pytest.approx(hand["coordination"], rel=1e-15)
    assert 3.0 < measured["coordination"] < 6.0
    np.testing.assert_allclose(measured["fabric"], hand["fabric"], rtol=1e-13, atol=1e-15)
    assert np.trace(measured["fabric"]) == pytest.approx(1.0, rel=1e-13)
    assert fields["fabric_anisotropy"][0] == pytest.approx(hand["anisotropy"], rel=1e-10)
    direction = fields["fabric_direction"][0]
    assert math.cos(math.radians(2 * (direction - hand["direction"]))) == pytest.approx(1.0, abs=1e-10)
    assert measured["sliding_fraction"] == pytest.approx(hand["sliding_fraction"], rel=1e-15)
    assert 0.0 < measured["sliding_fraction"] < 1.0  # sheared by 3e-3: some contacts slide, not all
    # Rotation: the mean angle of R R0^T, each disc's turn since the reference.
    R = _rotation_matrices()
    turn = np.einsum("nij,nkj->nik", R, R0)
    angles = np.arctan2(turn[:, 1, 0], turn[:, 0, 0])
    assert measured["rotation"] == pytest.approx(float(np.mean(angles)), rel=1e-9, abs=1e-15)
    assert abs(measured["rotation"]) > 1e-6  # a shear turns the discs


def test_the_native_engine_measures_the_same_sample_alike(rev100, spec100, cache_dir):
    native = make_rev(dataclasses.replace(spec100, engine="native"), cache_dir)
    native.restore(native.reference)
    rev100.restore(rev100.reference)
    yade, own = rev100.micro(), native.micro()
    assert own["void_ratio"] == pytest.approx(yade["void_ratio"], rel=1e-12)
    assert own["rotation"] == 0.0
    # The same discs and contacts, their forces from each engine's own contact law at rest.
    assert own["coordination"] == pytest.approx(yade["coordination"], abs=4 / spec100.n_discs)
    np.testing.assert_allclose(own["fabric"], yade["fabric"], atol=0.02)
    assert 0.0 <= own["sliding_fraction"] < 1.0


@pytest.mark.parametrize(
    ("angle", "phi_1", "phi_2"), [(0.0, 0.7, 0.3), (30.0, 0.6, 0.4), (90.0, 1.0, 0.0), (-45.0, 0.55, 0.45)]
)
def test_anisotropy_and_direction_of_known_fabrics(angle, phi_1, phi_2):
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    fabric = phi_1 * np.outer([c, s], [c, s]) + phi_2 * np.outer([-s, c], [-s, c])
    assert micro.fabric_anisotropy(fabric) == pytest.approx(2 * (phi_1 - phi_2), rel=1e-12)
    assert micro.fabric_direction(fabric) == pytest.approx(angle, abs=1e-9)


def test_absent_records_read_nan_and_wrapped_angles_stay_within_half_a_turn():
    absent = micro.fields(micro.absent(3))
    assert all(np.all(np.isnan(values)) for values in absent.values())
    assert set(absent) == set(micro.FIELDS)
    np.testing.assert_allclose(micro.wrapped(np.array([0.1, 2 * np.pi + 0.1, -np.pi - 0.1])), [0.1, 0.1, np.pi - 0.1])
