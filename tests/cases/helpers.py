"""Shared helpers of the cases tests."""

from __future__ import annotations

import os
import subprocess
import sys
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
