"""coupling.DemSettings' step_chord: at each commit the held "secant" tangent is Broyden-updated by the step's
chord, from the step's zero-increment trial to the committed increment and stress, so that the next step's
tangent predictor maps an increment with the last step's response.

One Gauss point of the 64-disc REV on the in-process pool: the reference state (the zero-increment trial), then
one compression increment with the forward tangent measured there, committed.
"""

from __future__ import annotations

import numpy as np
import pytest

from coupling import DemMaterial, DemSettings
from coupling.errors import CouplingSettingsError

INCREMENT = np.diag([4e-4, -1e-3])


def _after_one_step(spec, cache, step_chord: bool):
    """The held tangent (2, 2, 2, 2) after one committed step, the step's increment dF and change of P (2, 2)."""
    settings = DemSettings(tangent="secant", step_chord=step_chord)
    with DemMaterial(spec, 1, settings, pool="inprocess", cache_dir=cache) as material:
        P_start, _ = material.evaluate(np.eye(2)[None], tangent=True)  # the tangent predictor's first iterate
        P_end, measured = material.evaluate((np.eye(2) + INCREMENT)[None], tangent=True)
        material.commit()
        held = material.tangent_memory()["tangent"]
    return held[0], measured[0], INCREMENT, (P_end - P_start)[0]


def test_the_held_tangent_meets_the_steps_chord_after_a_commit(small_spec, rev_cache):
    held, measured, increment, change = _after_one_step(small_spec, rev_cache, step_chord=True)
    np.testing.assert_allclose(
        np.einsum("ijkl,kl->ij", held, increment), change, rtol=0, atol=1e-9 * np.abs(change).max()
    )
    # Broyden's least change: directions orthogonal to the step keep the measured tangent.
    orthogonal = np.array([[0.0, 1.0], [1.0, 0.0]])  # shear, orthogonal to the diagonal increment
    np.testing.assert_allclose(
        np.einsum("ijkl,kl->ij", held, orthogonal), np.einsum("ijkl,kl->ij", measured, orthogonal), rtol=1e-12
    )


def test_without_step_chord_the_held_tangent_is_the_measured_one_and_misses_the_chord(small_spec, rev_cache):
    held, measured, increment, change = _after_one_step(small_spec, rev_cache, step_chord=False)
    np.testing.assert_array_equal(held, measured)
    mismatch = np.abs(np.einsum("ijkl,kl->ij", held, increment) - change).max()
    assert mismatch > 1e-3 * np.abs(change).max()  # the tangent at the step's end is not the chord over it


def test_step_chord_needs_the_secant_tangent():
    with pytest.raises(CouplingSettingsError, match=r"expected tangent 'secant', got 'forward'"):
        DemSettings(tangent="forward", step_chord=True)
    with pytest.raises(CouplingSettingsError, match=r"step_chord must be True or False, got 'yes'"):
        DemSettings(tangent="secant", step_chord="yes")
