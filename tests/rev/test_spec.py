"""RevSpec / QuasiStatic validation, keys, round trips (no YADE needed)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from yade_rev import QuasiStatic, RevSpec, SpecError


def test_defaults_are_the_papers():
    s = RevSpec()
    assert (s.n_discs, s.diameter, s.diameter_ratio, s.kappa, s.kt_kn, s.friction) == (
        400,
        1e-3,
        0.5,
        1000,
        1,
        0.5,
    )
    assert s.k_n == 1000 * s.sigma0 and s.k_t == s.k_n
    assert s.radius_range == (2.5e-4, 5e-4)
    assert s.effects == ("friction", "normal_damping")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"effects": ("friction", "gravity")}, "unknown effect.*gravity"),
        ({"effects": "friction"}, "expected a tuple"),
        ({"n_discs": 0}, "n_discs = 0"),
        ({"n_discs": 2.5}, "n_discs = 2.5"),
        ({"diameter": -1e-3}, "diameter = -0.001"),
        ({"sigma0": 0.0}, "sigma0 = 0.0"),
        ({"kappa": 0}, "kappa = 0"),
        ({"kt_kn": -1.0}, "kt_kn = -1.0"),
        ({"friction": -0.1}, "friction = -0.1.*>= 0"),
        ({"diameter_ratio": 1.5}, r"diameter_ratio = 1.5.*\(0, 1\]"),
        ({"density": float("nan")}, "density = nan"),
        ({"seed": -1}, "seed = -1"),
        ({"effects": ("normal_damping", "cohesion")}, "cannot be combined"),
        ({"quasi_static": {"steps_per_strain": 1}}, "expected a QuasiStatic"),
    ],
)
def test_bad_spec_names_value_and_expectation(kwargs, match):
    with pytest.raises(SpecError, match=match):
        RevSpec(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"steps_per_strain": 0}, "steps_per_strain = 0"),
        ({"relax_tolerance": -1e-3}, "relax_tolerance"),
        ({"min_steps": 10, "max_steps": 5}, "max_steps = 5"),
        ({"min_relax_steps": -1}, "min_relax_steps"),
    ],
)
def test_bad_quasi_static(kwargs, match):
    with pytest.raises(SpecError, match=match):
        QuasiStatic(**kwargs)


def test_n_steps_uses_max_abs_entry_and_clips():
    qs = QuasiStatic(steps_per_strain=1e6, min_steps=100, max_steps=5000)
    assert qs.n_steps(np.diag([1.0, 1 - 1e-4])) == 100
    assert qs.n_steps(np.diag([1.0, 1 - 1e-3])) == 1000
    assert qs.n_steps(np.array([[1.0, 2e-3], [0, 1.0]])) == 2000
    assert qs.n_steps(np.diag([1.0, 1e-5])) == 5000
    assert qs.n_steps(np.eye(2)) == 100


def test_key_is_stable_and_ignores_quasi_static():
    a, b = RevSpec(n_discs=100), RevSpec(n_discs=100, quasi_static=QuasiStatic(steps_per_strain=3e6))
    assert a.key() == b.key() == RevSpec(n_discs=100).key()
    assert a.key() != RevSpec(n_discs=100, seed=1).key()
    assert RevSpec(effects=("normal_damping", "friction")).key() == RevSpec().key()


def test_dict_and_pickle_round_trip():
    s = RevSpec(n_discs=64, effects=("friction",), quasi_static=QuasiStatic(min_relax_steps=7))
    assert RevSpec.from_dict(s.to_dict()) == s
    assert pickle.loads(pickle.dumps(s)) == s


def test_the_two_relaxation_protocols_of_a_quasi_static_setting():
    qs = QuasiStatic(steps_per_strain=3e5, min_relax_steps=7, max_relax_steps=70, relax_tolerance=1e-2)
    none, relaxed = qs.loading_only(), qs.relaxed()
    assert not none.relaxes and none.steps_per_strain == 3e5
    default = QuasiStatic()
    assert (relaxed.min_relax_steps, relaxed.max_relax_steps, relaxed.relax_tolerance) == (
        default.min_relax_steps, default.max_relax_steps, default.relax_tolerance,
    ) and relaxed.steps_per_strain == 3e5  # fmt: skip
