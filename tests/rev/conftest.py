"""Session-scoped REV fixtures: one 100-disc sample prepared once per session (about 2 s)."""

from __future__ import annotations

import numpy as np
import pytest

from yade_rev import Rev, RevSpec

#: Shear plus compression: the non-trivial increment of the acceptance tests.
DF_SHEAR_COMPRESSION = np.array([[-2e-4, 3e-4], [1e-4, -1e-3]])


@pytest.fixture(scope="session")
def spec100() -> RevSpec:
    return RevSpec(n_discs=100)


@pytest.fixture(scope="session")
def rev100(spec100, cache_dir) -> Rev:
    rev = Rev(spec100, cache_dir=cache_dir)
    _ = rev.reference
    return rev


@pytest.fixture(scope="session")
def dF_shear() -> np.ndarray:
    return DF_SHEAR_COMPRESSION.copy()
