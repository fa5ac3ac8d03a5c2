"""``pip install -e .`` into a virtual environment that sees Debian's packages gives the ``femxdem`` command,
the CLI of ``python3 -m cases``, working from any folder: the shipped cases and meshes are found from the
package, not from the working folder. Offline: Debian's setuptools builds it (--no-build-isolation)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from cases.run_folder import STOPPED
from coupling.runfile import read_run
from tests.cases.helpers import ROOT


@pytest.mark.slow
def test_an_editable_install_gives_femxdem_from_any_folder(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=300)
    pip = [str(venv / "bin" / "pip"), "install", "--no-build-isolation", "--no-index", "-q", "-e", str(ROOT)]
    installed = subprocess.run(pip, capture_output=True, text=True, timeout=600)
    assert installed.returncode == 0, installed.stderr[-3000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"

    def femxdem(*args):
        return subprocess.run(["femxdem", *args], cwd=elsewhere, env=env, capture_output=True, text=True, timeout=600)

    helped = femxdem("--help")
    assert helped.returncode == 0 and helped.stdout.startswith("usage: femxdem"), helped.stderr[-2000:]
    listed = femxdem("list")
    assert listed.returncode == 0 and "oedometer" in listed.stdout, listed.stderr[-2000:]
    ran = femxdem("run", "oedometer", "--material", "elastic", "--set", "loading.n_steps=2", "--out", "runs/e")
    assert ran.returncode == 0, ran.stderr[-2000:]
    run = read_run(elsewhere / "runs" / "e" / "run.h5", checkpoint=False)
    assert run.status == "complete" and run.provenance["command"].startswith("femxdem run oedometer")
    assert run.provenance["version"] != "not installed" and not (elsewhere / "runs" / "e" / STOPPED).exists()
    assert femxdem("plot", "runs/e").returncode == 0
