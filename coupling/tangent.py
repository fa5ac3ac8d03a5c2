"""Tangent strategies: how A = dP/dF is built from REV runs (paper eq. 6 and alternatives).

A strategy names the offsets added to the increment for the extra runs and turns their stresses
into A. All arrays put the Gauss-point axis first: P (n, 2, 2), perturbed P (n, m, 2, 2),
A (n, 2, 2, 2, 2) with A[g, i, J, k, L] = dP_iJ / dF_kL.
"""

from __future__ import annotations

import numpy as np

from coupling.errors import CouplingSettingsError

STRATEGIES = ("forward", "central", "modified", "lagged", "secant", "elastic")
#: Steps a "lagged" tangent serves (the forward tangent of its first step, reused through the next ones,
#: predictor included) before it is measured again; a step cut drops it.
LAGGED_STEPS = 4
#: A "secant" tangent is not updated at a Gauss point whose increment moved by less than this (largest
#: entry) since the previous evaluation: below it the difference of two relaxed stresses measures the
#: REV's relaxation rather than its stiffness (measured: a remainder of 10-15 % of dP at 1e-6).
SECANT_MIN_STEP = 1.0e-6
# Unit two-point tensors e_kL in the order (k, L) = (0,0), (0,1), (1,0), (1,1).
UNIT_DIRECTIONS = np.eye(4).reshape(4, 2, 2)
# Default perturbation of F for the finite-difference tangents (coupling/README.md, "delta").
# The DEM response is smooth only on a small scale: bench/bench_tangent.py finds the forward and
# central tangents within 0.1 % of each other at delta = 1e-6 (noise 3e-7 to 9e-7 sigma0), 3 % at
# 1e-4 and 25 % at 1e-3. But Newton's corrections are 1e-4 to 1e-3, where the response is not that
# 1e-6 derivative (sliding, loading/unloading): on the undrained test (one Q8 element, 100 discs,
# 5 steps of 1e-3) Newton took 36, 42, 25, 27 and 40 iterations with delta = 1e-6, 1e-5, 1e-4, 3e-4,
# 1e-3, to the same stresses within 0.1 %. 1e-4 is the default: a tangent on the scale of the
# corrections it has to predict.
DEFAULT_DELTA = 1.0e-4


def check_strategy(name: str) -> str:
    """Return ``name`` if it is a known tangent strategy, else raise naming the known ones."""
    if name not in STRATEGIES:
        raise CouplingSettingsError(f"unknown tangent strategy {name!r}, expected one of {', '.join(STRATEGIES)}")
    return name


def offsets(strategy: str, delta: float) -> np.ndarray:
    """Offsets (m, 2, 2) added to the increment for the tangent runs of ``strategy``."""
    if strategy in ("forward", "modified", "lagged", "secant"):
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


def from_affine_stiffness(F: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """A (n, 2, 2, 2, 2) from the REV's affine contact stiffness S (n, 2, 2, 2, 2).

    Under an affine increment with velocity gradient l = dF F^-1 the Cauchy stress changes by
    dsigma = S : l + sigma l^T - tr(l) sigma (yade_rev.inspection.affine_stiffness), and
    P = J sigma F^-T changes by dP = J (tr(l) sigma + dsigma - sigma l^T) F^-T = J (S : l) F^-T:
    A_iJkL = J S_ijkm F^-1_Lm F^-1_Jj.
    """
    F_inv = np.linalg.inv(F)
    J = np.linalg.det(F)
    return J[:, None, None, None, None] * np.einsum("gijkm,gLm,gJj->giJkL", stiffness, F_inv, F_inv)


def secant_update(A: np.ndarray, step: np.ndarray, change: np.ndarray) -> np.ndarray:
    """Broyden's update of A (n, 2, 2, 2, 2) by one pair of samples per Gauss point: the increment moved by
    ``step`` (n, 2, 2) and P by ``change`` (n, 2, 2). Returns a new array: for each point whose step reaches
    SECANT_MIN_STEP, the least change of A (Frobenius) with A : step = change; elsewhere A unchanged.
    """
    n = len(A)
    matrix = A.reshape(n, 4, 4)  # rows iJ, columns kL
    s = step.reshape(n, 4)
    y = change.reshape(n, 4)
    moved = np.abs(s).max(axis=1) >= SECANT_MIN_STEP
    norm2 = np.where(moved, np.einsum("gk,gk->g", s, s), 1.0)
    mismatch = y - np.einsum("gik,gk->gi", matrix, s)
    update = np.einsum("gi,gk->gik", mismatch, s) / norm2[:, None, None]
    return (matrix + np.where(moved[:, None, None], update, 0.0)).reshape(A.shape)


def evaluated(strategy: str, delta: float, F: np.ndarray, P: np.ndarray, perturbed: np.ndarray, stiffness, held):
    """An evaluation's tangent A (n_gp, 2, 2, 2, 2): from the REVs' affine ``stiffness`` (n_gp, 2, 2, 2, 2) when
    they gave one, else from the ``perturbed`` P (n_gp, m, 2, 2) of the strategy's m > 0 offsets, else the
    ``held`` tangent (coupling.held_tangent: modified, the tangent of the step's first iteration; lagged, of an
    earlier step; secant, the last measured one, Broyden-updated by every evaluation since)."""
    if stiffness is not None:
        return from_affine_stiffness(F, stiffness)
    if perturbed.shape[1]:
        return from_perturbations(strategy, delta, P, perturbed)
    return held.tangent
