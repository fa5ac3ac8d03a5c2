"""Tangent strategies: how A = dP/dF is built from REV runs (paper eq. 6 and alternatives).

A strategy names the offsets added to the increment for the extra runs and turns their stresses
into A. All arrays put the Gauss-point axis first: P (n, 2, 2), perturbed P (n, m, 2, 2),
A (n, 2, 2, 2, 2) with A[g, i, J, k, L] = dP_iJ / dF_kL.
"""

from __future__ import annotations

import numpy as np

STRATEGIES = ("forward", "central", "modified", "elastic")
# Unit two-point tensors e_kL in the order (k, L) = (0,0), (0,1), (1,0), (1,1).
UNIT_DIRECTIONS = np.eye(4).reshape(4, 2, 2)
# Default perturbation of F for the finite-difference tangents (see coupling/README section in
# the project README: bench/bench_tangent.py measures the error against delta).
DEFAULT_DELTA = 1.0e-5


def check_strategy(name: str) -> str:
    """Return ``name`` if it is a known tangent strategy, else raise naming the known ones."""
    if name not in STRATEGIES:
        raise ValueError(f"unknown tangent strategy {name!r}, expected one of {', '.join(STRATEGIES)}")
    return name


def offsets(strategy: str, delta: float) -> np.ndarray:
    """Offsets (m, 2, 2) added to the increment for the tangent runs of ``strategy``."""
    if strategy in ("forward", "modified"):
        return delta * UNIT_DIRECTIONS
    if strategy == "central":
        return np.concatenate([delta * UNIT_DIRECTIONS, -delta * UNIT_DIRECTIONS])
    return np.zeros((0, 2, 2))


def from_perturbations(strategy: str, delta: float, stress: np.ndarray, perturbed: np.ndarray) -> np.ndarray:
    """A (n, 2, 2, 2, 2) from the main stress (n, 2, 2) and the offset runs' stresses (n, m, 2, 2)."""
    if strategy == "central":
        difference = (perturbed[:, :4] - perturbed[:, 4:]) / (2.0 * delta)
    else:
        difference = (perturbed - stress[:, None]) / delta
    # difference[g, kL, i, J] -> A[g, i, J, k, L]
    return np.moveaxis(difference.reshape(-1, 2, 2, 2, 2), (1, 2), (3, 4))


def from_spatial_stiffness(F: np.ndarray, cauchy: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """A (n, 2, 2, 2, 2) from a spatial stiffness C (n, 2, 2, 2, 2) with dsigma = C : d(eps).

    With l = dF F^-1, d(eps) = sym l and dw = skew l, the Cauchy stress rotates with the spin
    (dsigma = C : d(eps) + dw sigma - sigma dw) and P = J sigma F^-T gives
    dP = J (tr(l) sigma + dsigma - sigma l^T) F^-T.
    """
    F_inv = np.linalg.inv(F)
    J = np.linalg.det(F)
    # l[g, k, L, i, j] for dF = e_kL: l_ij = delta_ik F^-1_Lj
    eye = np.eye(2)
    l = np.einsum("ik,gLj->gkLij", eye, F_inv)
    eps = 0.5 * (l + np.swapaxes(l, -1, -2))
    spin = 0.5 * (l - np.swapaxes(l, -1, -2))
    dsigma = (
        np.einsum("gijmn,gkLmn->gkLij", stiffness, eps)
        + np.einsum("gkLim,gmj->gkLij", spin, cauchy)
        - np.einsum("gim,gkLmj->gkLij", cauchy, spin)
    )
    trace = np.einsum("gkLii->gkL", l)
    rate = trace[..., None, None] * cauchy[:, None, None] + dsigma - np.einsum("gim,gkLjm->gkLij", cauchy, l)
    dP = J[:, None, None, None, None] * np.einsum("gkLim,gjm->gkLij", rate, F_inv)
    return np.moveaxis(dP, (1, 2), (3, 4))
