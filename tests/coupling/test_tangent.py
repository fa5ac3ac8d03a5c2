"""coupling/tangent.py without YADE: the tangent assembly against synthetic materials whose A is known.

The stiffness C below has neither major nor minor symmetry and every F is far from I, so any swapped
index pair (i<->k, J<->L, i<->J, F^-1's two indices) changes the result by O(1): a wrong tangent
cannot pass by symmetry or by F ~ I.
"""

from __future__ import annotations

import numpy as np
import pytest

from coupling import tangent
from coupling.errors import CouplingSettingsError
from tests.coupling.tolerances import AFFINE_DIFFERENCE, AFFINE_STEP, LINEAR_DIFFERENCE

RNG = np.random.default_rng(2011)
# Stretches of 30-50 %, shears up to 0.8, not symmetric, det F > 0.
F_FAR = np.array(
    [
        [[1.4, 0.45], [-0.3, 0.7]],
        [[0.6, -0.4], [0.25, 1.3]],
        [[1.2, 0.8], [0.1, 0.9]],
    ]
)
N = len(F_FAR)
C = RNG.standard_normal((N, 2, 2, 2, 2))  # C[g, i, J, k, L], no symmetry at all


def _linear_P(F: np.ndarray) -> np.ndarray:
    """P (n, 2, 2) = C : F of the synthetic linear material, for F (n, 2, 2)."""
    return np.einsum("giJkL,gkL->giJ", C, F)


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_the_synthetic_data_have_no_symmetry_to_hide_a_swap():
    assert np.all(np.linalg.det(F_FAR) > 0.3)
    assert np.abs(F_FAR - np.eye(2)).max(axis=(1, 2)).min() >= 0.3
    for axes in [(0, 3, 4, 1, 2), (0, 2, 1, 3, 4), (0, 1, 2, 4, 3), (0, 3, 2, 1, 4), (0, 1, 4, 3, 2)]:
        assert _relative(C.transpose(axes), C) > 0.5, axes


@pytest.mark.parametrize("strategy", ["forward", "central", "modified"])
def test_from_perturbations_recovers_a_linear_stiffness(strategy):
    delta = tangent.DEFAULT_DELTA
    offsets = tangent.offsets(strategy, delta)
    stress = _linear_P(F_FAR)
    perturbed = np.stack([_linear_P(F_FAR + offset) for offset in offsets], axis=1)
    A = tangent.from_perturbations(strategy, delta, stress, perturbed)
    assert A.shape == (N, 2, 2, 2, 2)
    assert _relative(A, C) < LINEAR_DIFFERENCE


def test_from_perturbations_puts_the_perturbed_component_last():
    # One explicit entry: perturbing F_01 (direction 1) of a material with P_10 = 7 F_01 only.
    stiffness = np.zeros((1, 2, 2, 2, 2))
    stiffness[0, 1, 0, 0, 1] = 7.0
    offsets = tangent.offsets("forward", 0.5)
    stress = np.einsum("giJkL,gkL->giJ", stiffness, np.eye(2)[None])
    perturbed = np.einsum("giJkL,gmkL->gmiJ", stiffness, (np.eye(2) + offsets)[None])
    A = tangent.from_perturbations("forward", 0.5, stress, perturbed)
    assert A[0, 1, 0, 0, 1] == 7.0 and np.count_nonzero(A) == 1


def _affine_P(F0: np.ndarray, sigma0: np.ndarray, S: np.ndarray, F: np.ndarray) -> np.ndarray:
    """P = J sigma F^-T (n, 2, 2) near F0 for a Cauchy stress linear in l = (F - F0) F0^-1:
    sigma = sigma0 + S : l + sigma0 l^T - tr(l) sigma0 (the affine increment of yade_rev.inspection)."""
    l = np.einsum("gkL,gLm->gkm", F - F0, np.linalg.inv(F0))
    trace = np.trace(l, axis1=1, axis2=2)[:, None, None]
    sigma = sigma0 + np.einsum("gijkm,gkm->gij", S, l) + sigma0 @ np.swapaxes(l, 1, 2) - trace * sigma0
    return np.linalg.det(F)[:, None, None] * sigma @ np.swapaxes(np.linalg.inv(F), 1, 2)


def test_from_affine_stiffness_is_the_derivative_of_J_sigma_F_inverse_transpose():
    S = RNG.standard_normal((N, 2, 2, 2, 2))
    sigma0 = RNG.standard_normal((N, 2, 2))
    sigma0 = sigma0 + np.swapaxes(sigma0, 1, 2)
    h = AFFINE_STEP
    numeric = np.empty((N, 2, 2, 2, 2))
    for m, e in enumerate(tangent.UNIT_DIRECTIONS):
        k, L = divmod(m, 2)
        plus = _affine_P(F_FAR, sigma0, S, F_FAR + h * e)
        minus = _affine_P(F_FAR, sigma0, S, F_FAR - h * e)
        numeric[:, :, :, k, L] = (plus - minus) / (2 * h)
    A = tangent.from_affine_stiffness(F_FAR, S)
    assert A.shape == (N, 2, 2, 2, 2)
    assert _relative(A, numeric) < AFFINE_DIFFERENCE


def test_from_affine_stiffness_at_the_identity_is_the_stiffness():
    S = RNG.standard_normal((N, 2, 2, 2, 2))
    assert np.array_equal(tangent.from_affine_stiffness(np.tile(np.eye(2), (N, 1, 1)), S), S)


@pytest.mark.parametrize(
    ("strategy", "count"), [("forward", 4), ("modified", 4), ("secant", 4), ("central", 8), ("elastic", 0)]
)
def test_offsets_shapes_and_directions(strategy, count):
    offsets = tangent.offsets(strategy, 1e-4)
    assert offsets.shape == (count, 2, 2)
    if count:
        # direction m perturbs F_kL with m = 2 k + L; central runs the same directions negated after them
        assert np.array_equal(offsets[:4], 1e-4 * np.eye(4).reshape(4, 2, 2))
        assert offsets[1, 0, 1] == 1e-4 and offsets[2, 1, 0] == 1e-4
    if count == 8:
        assert np.array_equal(offsets[4:], -offsets[:4])


def test_unknown_strategy_names_the_known_ones():
    with pytest.raises(CouplingSettingsError, match=r"unknown tangent strategy .broyden., expected one of forward"):
        tangent.check_strategy("broyden")


def test_secant_update_meets_the_secant_condition_and_keeps_the_orthogonal_directions():
    """Broyden's update: after it A : step = change at every point that moved; a direction orthogonal
    to the step (in the 4-component sense) is mapped as before; the input is not modified."""
    A = RNG.standard_normal((N, 2, 2, 2, 2))
    before = A.copy()
    step = 1e-3 * RNG.standard_normal((N, 2, 2))
    change = _linear_P(step)
    updated = tangent.secant_update(A, step, change)
    assert np.array_equal(A, before)
    assert np.allclose(np.einsum("giJkL,gkL->giJ", updated, step), change, rtol=0, atol=1e-12 * np.abs(change).max())
    orthogonal = RNG.standard_normal((N, 2, 2))
    orthogonal -= (
        np.einsum("gkL,gkL->g", orthogonal, step)[:, None, None]
        / np.einsum("gkL,gkL->g", step, step)[:, None, None]
        * step
    )
    image = np.einsum("giJkL,gkL->giJ", updated, orthogonal)
    assert np.allclose(image, np.einsum("giJkL,gkL->giJ", A, orthogonal), rtol=0, atol=1e-12)


def test_secant_update_leaves_points_that_did_not_move():
    """A point whose increment moved by less than SECANT_MIN_STEP keeps its tangent bitwise (the DEM
    relaxation, not the stiffness, would make such a difference); the others are updated."""
    A = RNG.standard_normal((N, 2, 2, 2, 2))
    step = np.zeros((N, 2, 2))
    step[0, 0, 1] = 0.5 * tangent.SECANT_MIN_STEP
    step[1, 1, 1] = 2.0 * tangent.SECANT_MIN_STEP
    change = RNG.standard_normal((N, 2, 2))
    updated = tangent.secant_update(A, step, change)
    assert np.array_equal(updated[0], A[0]) and np.array_equal(updated[2], A[2])
    assert not np.array_equal(updated[1], A[1])
    assert np.allclose(np.einsum("iJkL,kL->iJ", updated[1], step[1]), change[1])


def test_secant_updates_along_four_independent_steps_recover_a_linear_stiffness():
    """On a linear material, Broyden's updates along the four unit directions in turn (each step's
    change the material's own) recover C from any start: the tangent a secant iteration converges to."""
    A = RNG.standard_normal((N, 2, 2, 2, 2))
    for direction in tangent.UNIT_DIRECTIONS:
        step = np.broadcast_to(1e-3 * direction, (N, 2, 2))
        A = tangent.secant_update(A, step, _linear_P(step))
    assert _relative(A, C) < 1e-12
