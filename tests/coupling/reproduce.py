"""Reproducibility checks that name what they found: bitwise, or YADE's rare round-off alternative.

A REV run from a restored state is bitwise reproducible except, about once in 1000 runs in a
long-lived process, an alternative trajectory some 1e-10 apart (the heap layout decides an
alignment-dependent path in YADE: bench/bench_determinism.py). Through the perturbation tangent
(1 / delta = 1e4) and Newton, that becomes up to ~1e-7 of an array's scale. A logic error (a wrong
state, a Gauss point's result given to another, a lost commit) shows as 1e-3 or more.
"""

from __future__ import annotations

import logging

import numpy as np

from tests.coupling.tolerances import ROUNDOFF

log = logging.getLogger(__name__)


def assert_reproduced(name: str, a: np.ndarray, b: np.ndarray, roundoff: float = ROUNDOFF) -> bool:
    """Assert ``a`` and ``b`` are bitwise equal or apart by YADE's round-off only; True if bitwise."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, f"{name}: shapes {a.shape} and {b.shape}"
    if np.array_equal(a, b):
        return True
    scale = max(float(np.abs(a).max()), float(np.abs(b).max()), 1e-300)
    relative = float(np.abs(a - b).max()) / scale
    assert relative <= roundoff, f"{name}: not reproduced, apart by {relative:.3e} of its scale (> {roundoff:g})"
    log.warning("%s: not bitwise, apart by %.2e of its scale (YADE's round-off alternative)", name, relative)
    return False
