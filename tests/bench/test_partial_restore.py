"""Smoke test of bench/diagnosis/partial_restore.py (the probe behind bench/diagnosis/README.md section 14):
it still runs on YADE as installed, and its reference holds (two runs after YADE's restore are bitwise equal)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_probe_runs_and_its_reference_is_bitwise(cache_dir):
    env = dict(os.environ, PYTHONPATH=str(ROOT), FEMXDEM_CACHE=str(cache_dir), OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "diagnosis" / "partial_restore.py"), "--discs", "50"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    assert "two runs after a full restore bitwise equal: True" in done.stdout, done.stdout
    assert "run after the in-place restore bitwise equal:" in done.stdout and "max |dP| / |P| =" in done.stdout
