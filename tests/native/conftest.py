"""Session fixtures of the cross-checks: one 100-disc sample prepared by YADE, on both engines."""

from __future__ import annotations

import dataclasses

import pytest

from yade_rev import RevSpec, make_rev


@pytest.fixture(scope="session")
def spec100() -> RevSpec:
    # Its own seed: tests/rev's session fixture must be the one that prepares RevSpec(n_discs=100).
    return RevSpec(n_discs=100, seed=7)


@pytest.fixture(scope="session")
def yade100(spec100, cache_dir):
    rev = make_rev(spec100, cache_dir)
    _ = rev.reference
    return rev


@pytest.fixture(scope="session")
def native100(spec100, yade100, cache_dir):
    rev = make_rev(dataclasses.replace(spec100, engine="native"), cache_dir)
    _ = rev.reference
    return rev
