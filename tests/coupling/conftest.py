"""Coupling fixtures: one small prepared REV sample per session (64 discs), shared by every test."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def small_spec():
    from yade_rev import RevSpec

    return RevSpec(n_discs=64, seed=11)


@pytest.fixture(scope="session")
def rev_cache(cache_dir, small_spec):
    """The cache folder with the small sample already prepared (workers then only load it)."""
    from yade_rev import Rev

    _ = Rev(small_spec, cache_dir=cache_dir).reference
    return cache_dir


@pytest.fixture
def compression():
    """A small compression-plus-shear increment of F (2, 2), on DemMaterial's 2^-40 grid."""
    return np.round(np.array([[2.0e-5, 3.0e-5], [0.0, -1.0e-4]]) * 2.0**40) / 2.0**40
