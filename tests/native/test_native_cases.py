"""The native engine through the project's commands: a FEM x DEM run and ``python3 -m cases crosscheck``."""

from __future__ import annotations

import numpy as np

from tests.cases.helpers import cli


def test_femxdem_completes_on_the_native_engine(tmp_path):
    """One element (4 Gauss points), 64 discs, two load steps of 2e-4: completes with the native REV."""
    out = tmp_path / "oed"
    proc = cli(
        "run", "oedometer", "--out", str(out), "--no-direct",
        "--set", "rev.n_discs=64", "--set", 'rev.engine="native"', "--set", "mesh.nx=1", "--set", "mesh.ny=1",
        "--set", "loading.n_steps=2", "--set", "loading.axial_strain=0.0004", "--set", 'pool.kind="inprocess"',
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'engine = "native"' in (out / "config.toml").read_text()
    assert (out / "run.h5").is_file() and (out / "fig2-oedometer.png").is_file()
    assert "run complete: 2 steps" in proc.stderr


def test_crosscheck_command_writes_the_figure_and_the_table(tmp_path):
    proc = cli(
        "crosscheck", "--discs", "50", "--path", "shear", "--strain", "2e-4", "--records", "2", "--out", str(tmp_path)
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    for suffix in ("png", "csv", "md"):
        assert (tmp_path / f"crosscheck-shear.{suffix}").is_file()
    assert (tmp_path / "chains-shear-yade.png").is_file() and (tmp_path / "chains-shear-native.png").is_file()
    data = np.genfromtxt(tmp_path / "crosscheck-shear.csv", delimiter=",", names=True)
    assert len(data) == 3
    for c in ("sxx", "syy", "sxy"):
        diff = np.abs(data[f"native_{c}"] - data[f"yade_{c}"])
        assert np.all(diff < 0.02 * np.abs(data["yade_syy"])), c
    assert "largest stress difference" in proc.stdout


def test_crosscheck_refuses_an_unknown_path(tmp_path):
    proc = cli("crosscheck", "--path", "triaxial", "--out", str(tmp_path))
    assert proc.returncode == 2 and "triaxial" in proc.stderr
