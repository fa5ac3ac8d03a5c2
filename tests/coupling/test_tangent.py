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


@pytest.mark.parametrize(("strategy", "count"), [("forward", 4), ("modified", 4), ("central", 8), ("elastic", 0)])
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
    with pytest.raises(CouplingSettingsError, match="unknown tangent strategy 'secant', expected one of forward"):
        tangent.check_strategy("secant")
