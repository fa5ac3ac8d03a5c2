"""A tiny version of each paper case runs end to end through the CLI (FEM x DEM with YADE at every
Gauss point, plus its direct-DEM reference) and writes all its outputs; the homogeneous cases agree
with the direct DEM; the undrained case keeps its area.

Tiny = 50 discs, 2 load steps of 1e-3 axial strain, in-process pool: about 15-20 s per case here.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from cases.figures import curves_of
from cases.results import deviation
from tests.cases.helpers import cli

TINY = [
    "--set",
    "rev.n_discs=50",
    "--set",
    "loading.n_steps=2",
    "--set",
    "loading.axial_strain=0.002",
    "--set",
    "direct.n_records=2",
    "--set",
    'pool.kind="inprocess"',
    "--set",
    "output.field_steps=[1, 2]",
]
# Stress agreement with the direct DEM, ||sigma_FEMxDEM - sigma_DEM|| / ||sigma_DEM|| at every record up to
# the peak (the target). Measured here with 50 discs: 0.03-0.7 % (no relaxation; 0.6-1.0 % relaxed).
TOLERANCE = 0.02
PAPER = ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained")
FIGURE = {
    "oedometer": "fig2-oedometer.png",
    "biaxial-drained-lubricated": "fig3-drained.png",
    "biaxial-drained-rough": "fig3-drained.png",
    "biaxial-undrained": "fig4-undrained.png",
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    done = {}
    for name in PAPER:
        out = base / name
        proc = cli("run", name, "--out", str(out), *TINY)
        done[name] = (out, proc)
    return done


@pytest.mark.parametrize("name", PAPER)
def test_tiny_case_writes_all_outputs(runs, name):
    out, proc = runs[name]
    assert proc.returncode == 0, proc.stderr[-3000:]
    for item in ("config.toml", "run.h5", "direct.h5", "fields.xdmf", "fields.h5", "run.log", FIGURE[name]):
        assert (out / item).is_file(), f"{name}: {item} missing"
    assert not out.with_name(out.name + ".partial").exists()
    assert f"figure: {out / FIGURE[name]}" in proc.stdout
    with h5py.File(out / "run.h5") as h5:
        assert h5.attrs["status"] == "complete"
        assert h5["fields/u"].shape[0] == 3 and h5["fields/F"].shape[1:] == (16, 2, 2)
        assert h5["history/rev_runs"][()].sum() > 0
    log = (out / "run.log").read_text()
    assert "REV runs" in log and "direct DEM done" in log
    if name == "biaxial-drained-rough":
        assert (out / "fields.png").is_file()


@pytest.mark.parametrize("name", ["oedometer", "biaxial-drained-lubricated", "biaxial-undrained"])
def test_homogeneous_case_overlays_direct_dem(runs, name):
    out, proc = runs[name]
    assert proc.returncode == 0, proc.stderr[-3000:]
    curves = curves_of(out)
    dev = deviation(curves["fem"], curves["direct"])
    print(f"{name}: stress deviation from direct DEM per record {np.round(100 * dev['per_record'], 3)} %")
    rel = dev["per_record"][1:]
    assert np.all(np.isfinite(rel))
    assert rel.max() < TOLERANCE, f"{name}: FEM x DEM vs direct DEM {100 * rel.max():.2f} % > {100 * TOLERANCE} %"


def test_undrained_keeps_the_area_and_stays_homogeneous(runs):
    out, proc = runs["biaxial-undrained"]
    assert proc.returncode == 0, proc.stderr[-3000:]
    fem = curves_of(out)["fem"]
    assert np.max(np.abs(fem.eps_v)) < 1e-12
    assert fem.eps_a[-1] == pytest.approx(0.002, rel=1e-9)
    with h5py.File(out / "run.h5") as h5:
        F = h5["fields/F"][()]
    # Periodic sides: every Gauss point keeps the same F (to the solver's round-off) and the sample shears.
    assert np.abs(F - F.mean(axis=1, keepdims=True)).max() < 1e-9
    assert np.abs(F[-1, :, 0, 1]).min() > 1e-5


def test_a_step_that_cannot_converge_stops_the_run_and_keeps_what_converged(tmp_path):
    out = tmp_path / "stopped"
    impossible = [
        *("--set", "solver.max_iterations=1", "--set", "solver.residual_tolerance=1e-12"),
        *("--set", "solver.acceptable_residual=1e-12", "--no-direct"),  # no best iterate is acceptable either
    ]
    proc = cli("run", "oedometer", "--out", str(out), *TINY, *impossible)
    assert proc.returncode == 3, proc.stderr[-3000:]  # published, and said: exit 3 and OUT/STOPPED
    assert "cases: run stopped: the run stopped after step 0" in proc.stderr
    assert "min_increment" in (out / "STOPPED").read_text()
    with h5py.File(out / "run.h5") as h5:
        assert h5.attrs["status"] == "stopped"
        assert "min_increment" in h5.attrs["message"]
        assert h5["history/step"][()].tolist() == [0], "nothing converged: only the reference state"
    assert "FEM x DEM stopped" in (out / "run.log").read_text()
    assert (out / "fig2-oedometer.png").is_file()


def test_plot_redraws_a_run_folder(runs):
    out, proc = runs["biaxial-drained-rough"]
    assert proc.returncode == 0, proc.stderr[-3000:]
    (out / "fields.png").unlink()
    again = cli("plot", str(out))
    assert again.returncode == 0 and (out / "fields.png").is_file()


def test_finished_run_cannot_be_resumed(runs):
    out, _ = runs["oedometer"]
    done = cli("run", "oedometer", "--out", str(out), "--resume", *TINY)
    assert done.returncode == 2 and "is a finished run" in done.stderr


def test_compare_draws_two_runs_side_by_side(runs, tmp_path):
    """`cases compare`: the curves of two drained runs on one figure and their fields on one colour scale;
    one folder alone is refused."""
    (rough, _), (lubricated, _) = runs["biaxial-drained-rough"], runs["biaxial-drained-lubricated"]
    proc = cli("compare", str(rough), str(lubricated), "--out", str(tmp_path / "cmp"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("fig3-drained.png", "compare-fields.png"):
        assert (tmp_path / "cmp" / name).is_file() and f"figure: {tmp_path / 'cmp' / name}" in proc.stdout
    alone = cli("compare", str(rough), "--out", str(tmp_path / "one"))
    assert alone.returncode == 2 and "two or more run folders" in alone.stderr


def test_the_report_adds_the_relaxed_twin_of_a_run_that_relaxes(runs, tmp_path):
    """A run whose REVs relax after every step gets its relaxed twin (relaxed before every record): the
    FEM x DEM follows it closer than the continuously loaded direct DEM (undrained: the path is kinematic,
    the twin exact). A run that does not relax (the shipped settings), or is not homogeneous, gets none."""
    from cases import direct
    from cases.report import add_twin

    for name in ("biaxial-undrained", "biaxial-drained-rough"):
        add_twin(runs[name][0], None)
        assert not (runs[name][0] / direct.TWIN_FILE).exists()
    relaxed = ["--set", "rev.quasi_static.min_relax_steps=100", "--set", "rev.quasi_static.max_relax_steps=20000"]
    out = tmp_path / "relaxed"
    proc = cli("run", "biaxial-undrained", "--out", str(out), *TINY, *relaxed)
    assert proc.returncode == 0, proc.stderr[-3000:]
    add_twin(out, None)
    curves = curves_of(out)
    assert len(curves["twin"].eps_a) == 3  # the reference and one record per load step
    to_twin = deviation(curves["fem"], curves["twin"])["per_record"][1:]
    to_direct = deviation(curves["fem"], curves["direct"])["per_record"][1:]
    print(f"undrained, 50 discs: to the twin {100 * to_twin} %, to the direct DEM {100 * to_direct} %")
    assert np.all(to_twin < to_direct)
