"""Compare a material's tangent with central differences of its own stress (also for the DEM tangent)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy import ndarray

from .errors import MaterialError, SettingsError
from .protocol import Material


@dataclass(frozen=True)
class TangentCheck:
    """Result of ``check_tangent``.

    Attributes:
        max_relative_error: max over Gauss points of max|A_numeric - A| / max|A_numeric|.
        relative_errors: (n_gp,) the same per Gauss point.
        numeric: (n_gp, 2, 2, 2, 2) central-difference tangent; material: (n_gp, 2, 2, 2, 2) the material's.
    """

    max_relative_error: float
    relative_errors: ndarray
    numeric: ndarray
    material: ndarray

    def passed(self, tolerance: float = 1e-6) -> bool:
        return bool(self.max_relative_error <= tolerance)


def check_tangent(material: Material, F: ndarray, step: float = 1e-6) -> TangentCheck:
    """Central differences of ``material.evaluate(F, tangent=False)`` with respect to each F_kL.

    Calls ``material.revert()`` after every evaluation, so path-dependent materials are probed from the
    same committed state each time (9 evaluations in all).

    Args:
        F: (n_gp, 2, 2) or (2, 2) deformation gradients; step: the perturbation of F_kL.
    """
    F = np.asarray(F, dtype=float)
    if F.shape == (2, 2):
        F = F[None]
    if F.ndim != 3 or F.shape[1:] != (2, 2):
        raise SettingsError(f"F must have shape (n_gp, 2, 2) or (2, 2), got {F.shape}")
    if not np.isfinite(step) or step <= 0:
        raise SettingsError(f"step must be finite and > 0, got {step!r}")
    _, A = material.evaluate(F, tangent=True)
    material.revert()
    A = np.asarray(A)
    if A.shape != (len(F), 2, 2, 2, 2):
        raise MaterialError(f"material tangent has shape {A.shape}, expected {(len(F), 2, 2, 2, 2)}")
    numeric = np.empty_like(A)
    for k in range(2):
        for L in range(2):
            dF = np.zeros((2, 2))
            dF[k, L] = step
            P_plus, _ = material.evaluate(F + dF, tangent=False)
            material.revert()
            P_minus, _ = material.evaluate(F - dF, tangent=False)
            material.revert()
            numeric[:, :, :, k, L] = (np.asarray(P_plus) - np.asarray(P_minus)) / (2 * step)
    scale = np.abs(numeric).reshape(len(F), -1).max(axis=1)
    errors = np.abs(numeric - A).reshape(len(F), -1).max(axis=1) / np.where(scale > 0, scale, 1.0)
    return TangentCheck(float(errors.max()), errors, numeric, A)
