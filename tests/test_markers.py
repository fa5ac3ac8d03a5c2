"""The markers cannot miss a test: a selection that holds no needs_yade test refuses YADE (in the process
and in its children), one without mpi tests refuses mpiexec, and a test that tried fails naming the marker
it lacks even when it caught the error (tests/conftest.py). Shown on tests/markers_probe.py in a child
pytest."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from tests.conftest import ROOT


def _probe(*args: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args, "tests/markers_probe.py"]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_an_unmarked_test_that_runs_yade_or_mpiexec_fails_naming_its_marker():
    done = _probe("-rA")
    out = done.stdout
    assert done.returncode == 1 and "3 failed, 1 passed" in out, out
    sections = re.split(r"\n_+ (test_\w+) _+\n", out.split("= FAILURES =")[-1])
    failures = dict(zip(sections[1::2], sections[2::2], strict=True))
    assert failures.keys() == {
        "test_imports_yade_in_this_process",
        "test_imports_yade_in_a_child_and_ignores_the_failure",
        "test_runs_mpiexec_and_ignores_the_failure",
    }, out
    assert "tried import yade, " in failures["test_imports_yade_in_this_process"]
    assert "tried import yade in a child process" in failures["test_imports_yade_in_a_child_and_ignores_the_failure"]
    assert all("mark it @pytest.mark.needs_yade" in text for name, text in failures.items() if "yade" in name)
    assert "tried mpiexec -n 1 true, " in failures["test_runs_mpiexec_and_ignores_the_failure"]
    assert "mark it @pytest.mark.mpi" in failures["test_runs_mpiexec_and_ignores_the_failure"]
    assert "PASSED tests/markers_probe.py::test_does_neither" in out


@pytest.mark.parametrize("expression", ["needs_yade", "not needs_yade"])
def test_every_test_is_either_yade_free_or_marked(expression):
    """Both selections together are the whole suite, and the YADE-free one holds the fem tests."""
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "--co", "-p", "no:cacheprovider", "-m", expression, "tests"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-2000:]
    selected = [line for line in done.stdout.splitlines() if "::" in line]
    fem = [line for line in selected if line.startswith("tests/fem/")]
    assert (len(fem) > 100) == (expression == "not needs_yade"), len(fem)
    rev = [line for line in selected if line.startswith("tests/rev/test_rev.py")]
    assert bool(rev) == (expression == "needs_yade"), len(rev)
