"""bench.study end to end on a two-point sweep (real FEM x DEM runs and direct DEMs, 50-100 discs)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from bench import study


def test_pareto_front_keeps_only_undominated_points():
    points = np.array([[1.0, 0.5], [2.0, 0.2], [3.0, 0.3], [0.5, 0.9], [4.0, 0.1], [2.5, np.nan]])
    assert sorted(study.pareto(points).tolist()) == [0, 1, 3, 4]


def test_fit_exponent_recovers_a_power_law():
    x = np.array([100.0, 200.0, 400.0, 800.0])
    assert study.fit_exponent(x, 3.0 * x**1.3) == pytest.approx(1.3)


def test_unknown_knob_is_one_line_and_status_2(capsys):
    assert study.main(["--quick", "--only", "no_such_knob"]) == 2
    assert "unknown knob" in capsys.readouterr().err


def test_two_point_sweep_writes_csv_and_figures(tmp_path, cache_dir, monkeypatch):
    monkeypatch.setenv("FEMXDEM_CACHE", str(cache_dir))
    out = tmp_path / "study"
    assert study.main(["--quick", "--only", "n_discs", "--out", str(out), "--workers", "1"]) == 0
    with open(out / "study.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["value"] for r in rows] == ["50", "100"]
    for row in rows:
        assert row["status"] == "complete"
        assert int(row["rev_runs"]) > 0 and int(row["dem_steps"]) > 0
        for name in ("wall_time", "coupling_error", "physics_error", "peak_error"):
            assert math.isfinite(float(row[name])), (name, row[name])
        # Two small steps from the same sample: the coupling reproduces its own direct DEM closely.
        assert float(row["coupling_error"]) < 0.05
    for name in ("study-front.png", "study-cost.png", "STUDY.md"):
        assert (out / name).stat().st_size > 0
    assert "| n_discs | 50 |" in (out / "STUDY.md").read_text()


def test_the_rough_mesh_knob_runs_the_heterogeneous_case_on_three_meshes():
    points = study.plan(study.extents()["default"], ("rough_mesh",))
    assert [p["value"] for p in points] == [1, 2, 3]
    assert {p["case"] for p in points} == {study.ROUGH_CASE}
    assert all("mesh.nx=3" in p["overrides"] for p in points[2:])
    tangents = next(k for k in study.extents()["default"].knobs if k.name == "tangent")
    assert {"secant", "lagged"} <= set(tangents.values)


def test_errors_are_measured_at_the_records_both_curves_have():
    """A run with twice the reference's records is compared at the common strains only: a straight line
    between the reference's records would miss the response's curvature (the 25 % error n_steps = 24 showed)."""
    from cases.results import Curve

    def curve(eps):
        ratio = np.sqrt(eps / eps.max())  # strongly curved near 0, rising to a peak at the end
        sigma_yy = -(1 + ratio) / (1 - ratio + 1e-300)
        cauchy = np.zeros((len(eps), 2, 2))
        cauchy[:, 0, 0], cauchy[:, 1, 1] = -1.0, np.where(eps > 0, sigma_yy, -1.0)
        return Curve("c", eps, np.zeros_like(eps), cauchy, 1.0)

    fine, coarse = curve(np.linspace(0, 0.012, 25)), curve(np.linspace(0, 0.012, 13))
    fine.cauchy[-1], coarse.cauchy[-1] = fine.cauchy[-2], coarse.cauchy[-2]  # finite ratio at the end
    assert study.ratio_error(fine, coarse)["max"] < 1e-12
