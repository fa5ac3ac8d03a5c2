"""Shared fixtures. Small REVs are expensive: fixtures that build one are session-scoped."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# One YADE thread per process whatever the caller's environment says (determinism, speed).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def root() -> Path:
    """The project's root folder."""
    return ROOT


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """A per-session cache folder for prepared REVs (kept apart from the user's cache)."""
    return tmp_path_factory.mktemp("rev-cache")
