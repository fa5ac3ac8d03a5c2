"""Session-scoped REV fixtures: one 100-disc sample prepared once per session (about 2 s), and the live-scene
capacity set for one test."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from yade_rev import Rev, RevSpec, live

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


@pytest.fixture(scope="session")
def loading_rev(spec100, cache_dir) -> Rev:
    """The 100-disc sample with the shipped cases' protocol (no relaxation)."""
    spec = dataclasses.replace(spec100, quasi_static=spec100.quasi_static.loading_only())
    rev = Rev(spec, cache_dir=cache_dir)
    _ = rev.reference
    return rev


@pytest.fixture
def capacity():
    """Set the live-scene capacity for one test, then put the default back."""
    yield live.set_capacity
    live.set_capacity(live.capacity_from_env())
