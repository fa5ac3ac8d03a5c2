"""Shared helpers of the cases tests."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from cases.cli import main

ROOT = Path(__file__).resolve().parents[2]


def cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``python3 -m cases ARGS`` under this interpreter (Debian's) from the project root."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "cases", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# A child inherits its parent's blocked and ignored signals across exec: a CI runner may start the suite
# with SIGINT blocked, and a run that never receives its Ctrl-C would hang the test that sends it.
_SIGNALS_DELIVERED = (
    "import os, signal, sys; stops = (signal.SIGINT, signal.SIGTERM); "
    "signal.pthread_sigmask(signal.SIG_UNBLOCK, stops); [signal.signal(s, signal.SIG_DFL) for s in stops]; "
    "os.execv(sys.argv[1], sys.argv[1:])"
)


def signalled_cases(*args: str, env: dict, stderr_limit: float = 300) -> subprocess.Popen:
    """``python3 -m cases ARGS`` started to receive SIGINT and SIGTERM whatever the test session's own signal
    mask (unblocked, default dispositions), stderr piped as text, stdout discarded. It is killed after
    ``stderr_limit`` seconds, so a test waiting on its stderr ends (and fails) instead of hanging."""
    command = [sys.executable, "-c", _SIGNALS_DELIVERED, sys.executable, "-m", "cases", *args]
    process = subprocess.Popen(command, cwd=ROOT, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    watchdog = threading.Timer(stderr_limit, process.kill)
    watchdog.daemon = True
    watchdog.start()
    return process


def tiny_run(folder: Path, cache_dir: Path, n_steps: int, axial_strain: float) -> Path:
    """A real run of the lubricated biaxial case into ``folder`` at the smallest size that exercises a run
    folder: 50-disc REVs, one Q8 element, ``n_steps`` steps to ``axial_strain``, in-process pool, a checkpoint
    every step, no direct DEM."""
    settings = {"rev.n_discs": 50, "loading.n_steps": n_steps, "loading.axial_strain": axial_strain, "mesh.nx": 1,
                "mesh.ny": 1, "pool.kind": '"inprocess"', "output.checkpoint_every": 1}  # fmt: skip
    overrides = [item for key, value in settings.items() for item in ("--set", f"{key}={value}")]
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("FEMXDEM_CACHE", str(cache_dir))
        assert main(["run", "biaxial-drained-lubricated", "--out", str(folder), "--no-direct", *overrides]) == 0
    return folder
