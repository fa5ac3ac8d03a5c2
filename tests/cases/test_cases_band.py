"""The band of a run (cases.band): a planted shear-strain band on the localising specimen's Gauss points is
found with its width and direction, a window that starts before the peak measures nothing and says why, and
``cases inspect RUN band`` prints the rule's result on a real run folder (the elastic check: no band)."""

from __future__ import annotations

import numpy as np
import pytest

from cases.band import run_band
from cases.build import make_mesh
from cases.cli import main
from cases.config import load_case
from cases.gauss_points import gauss_positions
from cases.results import Curve
from coupling.runfile import RunData

SIGMA = 0.12  # the planted band's Gaussian profile of shear strain
FWHM = 2 * np.sqrt(2 * np.log(2)) * SIGMA
N_RECORDS = 11


def _shearing(gamma: np.ndarray) -> np.ndarray:
    """Gradients (n, 2, 2) of simple shear whose maximum engineering shear strain is ``gamma`` (n,)."""
    F = np.tile(np.eye(2), (len(gamma), 1, 1))
    # Green-Lagrange of simple shear k: E11 = 0, E22 = k^2 / 2, E12 = k / 2; gamma = sqrt(k^2 + k^4 / 4).
    k = np.sqrt(2 * (np.sqrt(1 + gamma**2) - 1))
    F[:, 0, 1] = k
    return F


def _planted_run(case, direction: float, peak_record: int) -> tuple[RunData, Curve]:
    """A run of the localising specimen whose Gauss points shear uniformly up to ``peak_record``, then only
    inside a Gaussian band through the centre along ``direction`` degrees; its curve peaks at that record."""
    mesh = make_mesh(case)
    n_gp = 4 * len(mesh.elements)
    points, _ = gauss_positions(mesh.nodes, mesh.elements, mesh.element_type, np.zeros((1, len(mesh.nodes), 2)), n_gp)
    angle = np.radians(direction)
    across = (points - [0.5, 1.0]) @ np.array([-np.sin(angle), np.cos(angle)])
    band = np.exp(-(across**2) / (2 * SIGMA**2))
    run = RunData({}, mesh.nodes, mesh.elements, mesh.element_type, node_sets=mesh.node_sets,
                  edge_sets=mesh.edge_sets)  # fmt: skip
    eps_a = np.linspace(0.0, 0.05, N_RECORDS)
    for record, strain in enumerate(eps_a):
        gamma = 0.01 * min(record, peak_record) + 0.02 * max(record - peak_record, 0) * band
        u = np.zeros((len(mesh.nodes), 2))
        u[:, 1] = -strain * mesh.nodes[:, 1]
        run.append({"step": record}, {}, {"u": u, "F": _shearing(gamma)})
    ratio = np.minimum(np.arange(N_RECORDS), peak_record) - 0.1 * np.maximum(np.arange(N_RECORDS) - peak_record, 0)
    cauchy = np.zeros((N_RECORDS, 2, 2))
    cauchy[:, 0, 0], cauchy[:, 1, 1] = -1.0, -1.0 - 0.1 * ratio
    return run, Curve("planted", eps_a, np.zeros(N_RECORDS), cauchy, 1.0)


@pytest.mark.parametrize("direction", [55.0, 125.0])
def test_a_planted_band_is_found_with_its_width_and_direction(direction):
    case = load_case("biaxial-drained-localising")
    run, curve = _planted_run(case, direction, peak_record=4)
    band = run_band(case, run, curve)
    assert band.width == pytest.approx(FWHM, rel=0.25), band.text()
    assert abs((band.direction - direction + 90) % 180 - 90) <= 8, band.text()
    assert band.window == pytest.approx((0.04, 0.05)) and "wide, along" in band.text()


def test_a_window_that_starts_before_the_peak_measures_nothing():
    case = load_case("biaxial-drained-localising")
    run, curve = _planted_run(case, 60.0, peak_record=9)
    band = run_band(case, run, curve)
    assert band.width is None and "before the peak" in band.text(), band.text()
    assert run_band(case, run, curve, window=0.05).width is not None  # the last record alone is past it
    with pytest.raises(ValueError, match="0 < window < 1"):
        run_band(case, run, curve, window=1.5)


def test_inspect_band_prints_one_line_on_a_run_without_a_peak(tmp_path, capsys):
    out = tmp_path / "elastic"
    check = ["--material", "elastic", "--preset", "quick", "--set", "solver.stepping.target_dF=1.0"]
    assert main(["run", "biaxial-drained-localising", "--out", str(out), "--no-direct", *check]) == 0
    capsys.readouterr()
    assert main(["inspect", str(out), "band"]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 1 and printed[0].startswith("no band measured over eps_a "), printed
