"""Small-tensor mechanics of the curves and maps: principal stresses and the shear strain.

Arrays have the record or Gauss-point axes first and the tensor indices last ((..., 2, 2)).
"""

from __future__ import annotations

import numpy as np
from numpy import ndarray


def principal(cauchy: ndarray) -> tuple[ndarray, ndarray]:
    """Principal stresses (s1 <= s2, tension positive) of (..., 2, 2) tensors, each (...,)."""
    sym = 0.5 * (cauchy + np.swapaxes(cauchy, -1, -2))
    values = np.linalg.eigvalsh(sym)
    return values[..., 0], values[..., 1]


def shear_strain(F: ndarray) -> ndarray:
    """Maximum engineering shear strain of the Green-Lagrange strain E of (..., 2, 2) gradients F,
    gamma = 2 sqrt(((E11 - E22)/2)^2 + E12^2), shape (...,)."""
    E = 0.5 * (np.swapaxes(F, -1, -2) @ F - np.eye(2))
    return 2.0 * np.sqrt(((E[..., 0, 0] - E[..., 1, 1]) / 2) ** 2 + E[..., 0, 1] ** 2)
