"""The CLI: --help everywhere; bad input exits 2 with one line and leaves no folder behind."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.cases.helpers import ROOT, cli


@pytest.mark.parametrize("command", [[], ["list"], ["run"], ["plot"], ["figures"], ["batch"]])
def test_help(command):
    done = cli(*command, "--help")
    assert done.returncode == 0 and "usage: python3 -m cases" in done.stdout


def test_list_names_the_four_cases():
    done = cli("list")
    assert done.returncode == 0
    for name in ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained"):
        assert name in done.stdout


BAD = [
    (["run", "triaxial"], "unknown case 'triaxial'"),
    (["run", "oedometer", "--set", "rev.n_dics=100"], "unknown key rev.n_dics"),
    (["run", "oedometer", "--set", "loading.n_steps=two"], "loading.n_steps = 'two'"),
    (["run", "oedometer", "--set", "rev.friction=-1"], "friction"),
    (["run", "oedometer", "--preset", "slow"], "unknown preset 'slow'"),
    (["run", "oedometer", "--set", 'mesh.file="/nonexistent.msh"'], "no such file"),
    (["run", "oedometer", "--resume"], "no interrupted run"),
    (["run", "biaxial-drained-rough", "--set", 'direct.path="none"', "--direct-dem"], "no direct-DEM path"),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_input_exits_2_with_one_line(tmp_path, args, message):
    out = tmp_path / "run"
    done = cli(*args, "--out", str(out))
    assert done.returncode == 2, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("cases: error: ") and message in lines[0], done.stderr
    assert list(tmp_path.iterdir()) == [], "a bad run left something behind"


def test_inconsistent_case_file_exits_2(tmp_path):
    text = (ROOT / "cases" / "biaxial-drained-lubricated.toml").read_text()
    bad = tmp_path / "bad.toml"
    # A pressure on the bottom, which the case already holds in y (its normal component).
    inconsistent = text.replace("[loading]", '[[boundary]]\nset = "bottom"\npressure = 1.0\n\n[loading]', 1)
    assert inconsistent != text
    bad.write_text(inconsistent)
    done = cli("run", str(bad), "--out", str(tmp_path / "run"))
    assert done.returncode == 2 and "both fix and pressure" in done.stderr, done.stderr
    assert not (tmp_path / "run").exists() and not (tmp_path / "run.partial").exists()


def test_main_module_runs_under_debians_python():
    assert sys.executable.startswith("/usr/bin/python3")
    done = subprocess.run([sys.executable, "-m", "cases", "list"], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0
