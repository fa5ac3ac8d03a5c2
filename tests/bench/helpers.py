"""Shared helpers of the bench tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def project_python(*args: str, cache_dir: Path, timeout: float) -> subprocess.CompletedProcess:
    """Run this interpreter (Debian's) with ``args`` from the project root, on the project's modules, one
    YADE thread, and the test session's REV cache."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), FEMXDEM_CACHE=str(cache_dir), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
