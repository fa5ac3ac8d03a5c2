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


def test_a_retired_key_exits_2_naming_the_new_one(tmp_path):
    done = cli("run", "oedometer", "--set", "tangent.max_increment=0.01", "--out", str(tmp_path / "run"))
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "cases: error: tangent.max_increment: renamed tangent.max_dF "
        "(the |dF| guard of one iterate; solver.stepping.max_increment is the largest load step)"
    )


@pytest.mark.parametrize(
    ("error", "status", "line"),
    [
        ("cases.errors:CaseError", 2, "cases: error: bad value"),
        ("cases.errors:RunFolderError", 2, "cases: error: bad value"),
        ("fem.errors:ConvergenceError", 1, "cases: run failed: ConvergenceError: bad value"),
        ("coupling.errors:WorkerError", 1, "cases: run failed: WorkerError: worker 3: bad value"),
        ("yade_rev.errors:RelaxationError", 1, "cases: run failed: RelaxationError: bad value"),
    ],
)
def test_the_cli_decides_by_the_error_class(monkeypatch, capsys, error, status, line):
    """One line and the status by class, whatever module raised it."""
    import importlib

    from cases import cli as cli_module

    module, name = error.split(":")
    cls = getattr(importlib.import_module(module), name)
    args = {"ConvergenceError": ("bad\nvalue", None, []), "WorkerError": (3, "bad value")}.get(name, ("bad value",))

    def fail(_args):
        raise cls(*args)

    monkeypatch.setattr(cli_module, "_dispatch", fail)
    assert cli_module.main(["list"]) == status
    assert capsys.readouterr().err.strip() == line


def test_the_cli_shows_the_traceback_of_a_bug(monkeypatch):
    from cases import cli as cli_module

    def fail(_args):
        raise KeyError("a bug")

    monkeypatch.setattr(cli_module, "_dispatch", fail)
    with pytest.raises(KeyError, match="a bug"):
        cli_module.main(["list"])
