"""Tests that do what an unmarked test must not: run only by tests/test_markers.py, which checks that a
selection without needs_yade (or mpi) tests fails each of them naming the marker. Not collected by a plain
``pytest tests`` (its name does not start with test_)."""

from __future__ import annotations

import shutil
import subprocess
import sys


def test_imports_yade_in_this_process():
    from yade_rev import yade

    yade()


def test_imports_yade_in_a_child_and_ignores_the_failure():
    code = "from yade_rev import yade; yade()"
    subprocess.run([sys.executable, "-c", code], capture_output=True, check=False, timeout=120)


def test_runs_mpiexec_and_ignores_the_failure():
    subprocess.run([shutil.which("mpiexec") or "mpiexec", "-n", "1", "true"], capture_output=True, check=False)


def test_does_neither():
    assert "yade" not in sys.modules
