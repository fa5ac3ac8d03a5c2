"""Smoke test of bench/diagnosis/partial_restore.py (the probe behind bench/diagnosis/README.md section 14):
it still runs on YADE as installed, and its reference holds (two runs after YADE's restore are bitwise equal)."""

from __future__ import annotations

from tests.bench.helpers import ROOT, project_python


def test_the_probe_runs_and_its_reference_is_bitwise(cache_dir):
    script = str(ROOT / "bench" / "diagnosis" / "partial_restore.py")
    done = project_python(script, "--discs", "50", cache_dir=cache_dir, timeout=300)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    assert "two runs after a full restore bitwise equal: True" in done.stdout, done.stdout
    assert "run after the in-place restore bitwise equal:" in done.stdout and "max |dP| / |P| =" in done.stdout
