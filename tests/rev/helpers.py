"""Shared constants of the yade_rev tests."""

from __future__ import annotations

import numpy as np

#: Increments of F that open and close contacts (compression, shear, a reversal).
INCREMENTS = [
    np.array([[3e-4, 0.0], [0.0, -1e-3]]),
    np.array([[1e-4, 2e-4], [0.0, -2e-3]]),
    np.array([[-2e-4, 0.0], [1e-4, 1e-3]]),
]
