"""The relaxation's stress noise (yade_rev.relaxation): what it reads, that reading it changes nothing in
the trajectory, and that both engines report it."""

from __future__ import annotations

import numpy as np
import pytest

from yade_rev import QuasiStatic, omega, scene
from yade_rev.relaxation import NOISE_EVERY, NOISE_SAMPLES, RELAX_CHECK_EVERY, relax, stress_noise


def test_the_noise_is_half_the_range_of_the_last_readings():
    readings = [np.full((2, 2), v) for v in (9.0, 1.0, 2.0, 4.0, 3.0, 0.0)]
    np.testing.assert_array_equal(stress_noise(readings[-NOISE_SAMPLES:]), np.full((2, 2), 2.0))
    np.testing.assert_array_equal(stress_noise(readings[:1]), np.zeros((2, 2)))


def test_relax_counts_steps_as_before_and_reads_the_last_blocks():
    """A fake sample whose unbalanced force halves every 10 steps and whose P is the step count."""
    steps, unbalanced = [0], lambda: 0.5 ** (steps[0] / 10.0)

    def run(n):
        steps[0] += n

    qs = QuasiStatic(min_relax_steps=100, relax_tolerance=1e-4, max_relax_steps=20_000)
    out = relax(qs, run, unbalanced, lambda: np.full((2, 2), float(steps[0])))
    # 0.5 ** 13.3 = 1e-4: the tolerance is met after 140 steps (100, then four blocks of 10)
    assert out.steps == steps[0] == 140 and out.unbalanced <= 1e-4
    # readings at 20, 40, ..., 100 then 110, ..., 140: the last five span 100..140
    assert RELAX_CHECK_EVERY == 10 and NOISE_EVERY == 20
    np.testing.assert_array_equal(out.noise, np.full((2, 2), 20.0))
    capped = relax(
        QuasiStatic(min_relax_steps=0, max_relax_steps=30, relax_tolerance=1e-9),
        run,
        lambda: 1.0,
        lambda: np.zeros((2, 2)),
    )
    assert capped.steps == 30


def test_reading_the_stress_changes_nothing_in_the_trajectory(rev100, dF_shear):
    """The relaxation with its readings against the same relaxation stepped by hand without them."""
    qs = QuasiStatic(min_relax_steps=100, relax_tolerance=1e9)  # exactly 100 relaxation steps
    read, _ = rev100.advance(rev100.reference, dF_shear, keep_state=False, quasi_static=qs)
    rev100.restore(rev100.reference)
    bare = rev100.deform(dF_shear, quasi_static=qs, relax=False)
    for _ in range(100):
        omega().step()
    assert bare.relax_steps == 0 and np.array_equal(bare.stress_noise, np.zeros((2, 2)))
    assert np.array_equal(scene.cauchy_stress(), read.cauchy)
    assert read.relax_steps == 100
    # The noise: finite, non-negative, small against the stress (sigma0 = 1e5 Pa) but not zero.
    assert np.all(read.stress_noise >= 0) and 0 < read.stress_noise.max() < 0.05 * rev100.spec.sigma0


@pytest.mark.parametrize("engine", ["native"])
def test_the_native_engine_reports_its_noise_too(engine, cache_dir):
    from yade_rev import RevSpec, make_rev

    rev = make_rev(RevSpec(n_discs=50, engine=engine), cache_dir=cache_dir)
    result, _ = rev.advance(rev.reference, np.array([[2e-4, 0.0], [0.0, -5e-4]]), keep_state=False)
    assert result.stress_noise.shape == (2, 2) and 0 < result.stress_noise.max() < 0.05 * rev.spec.sigma0


def test_no_relaxation_when_max_relax_steps_is_zero(rev100, dF_shear):
    """max_relax_steps = 0: the increment's loading only (the same bits as deform(relax=False)), no
    warning, no noise; and a minimum above that maximum is refused."""
    from yade_rev import SpecError

    none = QuasiStatic(min_relax_steps=0, max_relax_steps=0)
    assert not none.relaxes and QuasiStatic().relaxes
    unrelaxed, _ = rev100.advance(rev100.reference, dF_shear, keep_state=False, quasi_static=none)
    rev100.restore(rev100.reference)
    bare = rev100.deform(dF_shear, quasi_static=none, relax=False)
    assert unrelaxed.relax_steps == 0 and np.array_equal(unrelaxed.cauchy, bare.cauchy)
    assert np.array_equal(unrelaxed.stress_noise, np.zeros((2, 2))) and unrelaxed.unbalanced > 0
    with pytest.raises(SpecError, match="max_relax_steps = 0: expected >= min_relax_steps = 100"):
        QuasiStatic(max_relax_steps=0)
    with pytest.raises(SpecError, match="max_relax_steps = -1: expected an int >= 0"):
        QuasiStatic(min_relax_steps=0, max_relax_steps=-1)
