"""Ctrl-C (SIGINT) or SIGTERM stops a run after its current step, saved with a checkpoint and one line;
``--resume`` then finishes it as an uninterrupted run would. Real runs of the quick lubricated
case (one Q8 element, 100 discs, 6 steps) without their direct DEM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from coupling.runfile import read_run
from tests.cases.helpers import ROOT, signalled_cases
from tests.coupling.reproduce import assert_reproduced

ARGS = ("run", "biaxial-drained-lubricated", "--preset", "quick", "--no-direct", "--workers", "2")


def _env(cache_dir):
    # One FEMXDEM_CACHE for every run: it holds the key that signs the checkpoint's states.
    return {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg", "FEMXDEM_CACHE": str(cache_dir)}


def _cli(cache_dir, *args, fault=None):
    env = _env(cache_dir) | ({"COUPLING_FAULT": fault} if fault else {})
    return subprocess.run([sys.executable, "-m", "cases", *args], cwd=ROOT, env=env, capture_output=True, text=True)


@pytest.fixture(scope="module")
def reference(cache_dir, tmp_path_factory):
    """The uninterrupted run's run.h5."""
    out = tmp_path_factory.mktemp("reference") / "run"
    done = _cli(cache_dir, *ARGS, "--out", str(out))
    assert done.returncode == 0, done.stderr[-2000:]
    return read_run(out / "run.h5")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_after_the_step_and_resume_finishes_it(tmp_path, cache_dir, signum, reference):
    out = tmp_path / "run"
    stage = out.with_name("run.partial")
    process = signalled_cases(*ARGS, "--out", str(out), env=_env(cache_dir), stderr_limit=600)
    deadline = time.monotonic() + 300
    while not (stage / "run.h5").is_file():
        assert process.poll() is None and time.monotonic() < deadline, "the run ended before it started"
        time.sleep(0.2)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=300)
    lines = [line for line in stderr.splitlines() if line.startswith("cases: ")]
    assert process.returncode == 130 and len(lines) == 1 and "interrupted after step" in lines[0], stderr[-2000:]
    stopped = read_run(stage / "run.h5")
    assert stopped.status == "interrupted" and stopped.checkpoint.step == stopped.n_records - 1 >= 1
    resumed = _cli(cache_dir, *ARGS, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    final = read_run(out / "run.h5")
    assert final.status == "complete" and final.n_records == reference.n_records
    assert_reproduced("u after an interrupted and resumed run", final.u, reference.u)


@pytest.mark.parametrize("step", [2, pytest.param(4, marks=pytest.mark.slow)])
def test_a_killed_driver_resumes_to_the_uninterrupted_result(tmp_path, cache_dir, reference, step):
    """The driver SIGKILLed right after step N was saved (COUPLING_FAULT="driver:kill@N"): the folder
    stays OUT.partial, --resume continues from its last checkpoint, and the result is the clean run's."""
    out = tmp_path / "run"
    killed = _cli(cache_dir, *ARGS, "--out", str(out), fault=f"driver:kill@{step}")
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    assert read_run(out.with_name("run.partial") / "run.h5").n_records == step + 1
    resumed = _cli(cache_dir, *ARGS, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    final = read_run(out / "run.h5")
    assert final.status == "complete" and final.n_records == reference.n_records
    assert not list(out.glob(".*.tmp")), "a killed writer's temporary was published"
    for name in ("u", "F", "P"):
        assert_reproduced(f"{name} after a killed driver and a resume", final.field(name), reference.field(name))
