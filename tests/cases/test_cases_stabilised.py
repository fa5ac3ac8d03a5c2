"""What a run's stabilised steps (fem.NewtonSettings.stabilisation) become in the summary and the figures."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

from cases import plots
from cases.results import Curve, stabilised_steps

matplotlib.use("Agg")


def _run(columns: dict) -> SimpleNamespace:
    return SimpleNamespace(column=columns.get)


def test_the_summary_counts_the_stabilised_steps_and_the_springs_share_of_the_work():
    # Row 0 is the reference state; a file from before the columns has NaN in its older rows.
    run = _run({
        "stabilising": np.array([0.0, np.nan, 0.0, 0.17, 0.03, 0.0]),
        "stabilising_work": np.array([0.0, np.nan, 0.0, 2.0, 1.0, 0.0]),
        "work": np.array([0.0, np.nan, 40.0, -2.0, 10.0, 48.0]),
    })  # fmt: skip
    numbers = stabilised_steps(run)
    assert numbers["stabilised"] == 2 and numbers["stabilising_max"] == 0.17
    assert numbers["stabilising_work_share"] == pytest.approx(3.0 / 100.0)
    assert stabilised_steps(_run({"stabilising": np.zeros(4)})) == {}
    assert stabilised_steps(_run({})) == {}


def test_the_drained_figure_marks_the_stabilised_steps(tmp_path, monkeypatch):
    eps = np.linspace(0.0, 0.05, 6)
    cauchy = np.zeros((6, 2, 2))
    cauchy[:, 0, 0], cauchy[:, 1, 1] = -1.0, -1.0 - 10 * eps
    curve = Curve("FEM x DEM", eps, 0 * eps, cauchy, 1.0, stabilising=np.array([0, 0, 0.2, 0.05, 0, 0.0]))
    labels = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: labels.extend(t.get_label() for t in fig.axes[0].lines))
    plots.fig3_drained([curve], "test", tmp_path / "fig3.png")
    assert "stabilised (2, force up to 0.2)" in labels
