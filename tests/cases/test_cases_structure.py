"""The layering inside cases: the figures of one run below the runner, the paper's report above it,
one function per kind of case for the figures and the report's rows."""

from __future__ import annotations

import ast

import numpy as np
import pytest

from tests.cases.helpers import ROOT

# Who may import whom inside cases (static, from the AST): the report is above everything.
BELOW_REPORT = ("runner", "figures", "plots", "results", "mechanics", "build", "direct", "config", "sections")


def _cases_imports(module: str) -> set[str]:
    tree = ast.parse((ROOT / "cases" / f"{module}.py").read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("cases"):
            names.add(node.module.split(".")[1] if "." in node.module else node.names[0].name)
            if node.module == "cases":
                names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name.split(".")[1] for a in node.names if a.name.startswith("cases."))
    return names


@pytest.mark.parametrize("module", BELOW_REPORT)
def test_nothing_below_the_report_imports_it(module):
    assert "report" not in _cases_imports(module)


def test_the_runner_imports_the_figures_of_one_run_not_the_report():
    assert "figures" in _cases_imports("runner") and "runner" in _cases_imports("report")
    assert "runner" not in _cases_imports("figures")


def test_plots_hold_no_mechanics():
    from cases import plots

    assert not hasattr(plots, "principal") and plots.shear_strain.__module__ == "cases.mechanics"


def test_every_direct_path_has_its_figures_and_report_rows():
    from cases.figures import FIGURES
    from cases.report import ROWS
    from cases.sections import DIRECT_PATHS

    kinds = set(DIRECT_PATHS) - {"none"}
    assert set(FIGURES) == kinds and set(ROWS) == kinds


def test_report_rows_of_each_kind(tmp_path):
    """The row functions on synthetic curves: two rows of nine cells each, the numbers in them."""
    from cases.config import load_case
    from cases.report import ROWS, Entry
    from cases.results import Curve

    eps = np.linspace(0.0, 0.01, 6)
    ratio = np.array([0.0, 0.3, 0.6, 0.5, 0.45, 0.44])
    cauchy = np.zeros((6, 2, 2))
    cauchy[:, 1, 1] = -1e5 * (1 + ratio)  # sigma_yy, compression
    cauchy[:, 0, 0] = -1e5 * (1 - 0.1 * eps)
    fem = Curve("fem", eps, -0.1 * eps, cauchy, 1e5)
    ref = Curve("direct DEM", eps, -0.1 * eps, cauchy * 1.01, 1e5)
    numbers = {"wall_time": 12.0, "rev_runs": 40, "saved_runs": 8, "direct_wall_time": 3.0}
    numbers |= {"newton_median": 3.0, "newton_max": 21.0, "kept": 5}
    for name in ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained"):
        case = load_case(name)
        entry = Entry(name, name, tmp_path, case, {"fem": fem, "direct": ref}, numbers)
        rows = ROWS[case.direct.path](entry, ref)
        assert len(rows) == 2 and all(r.count("|") == 10 for r in rows), rows
        assert "12 (+3 direct)" in rows[0] and "40 (+8)" in rows[0] and rows[0].endswith("| 3, 21 | 5 (n/a) |")
        deviation = "not homogeneous" if not case.homogeneous else "0.99 %"  # 1 - 1/1.01
        assert deviation in rows[0], rows


def test_report_rows_name_the_relaxed_twin_when_the_run_has_one(tmp_path):
    """A homogeneous run's deviation cell adds its deviation from the relaxed twin (cases.direct.TWIN_FILE)."""
    from cases.config import load_case
    from cases.report import ROWS, Entry
    from cases.results import Curve

    eps = np.linspace(0.0, 0.01, 6)
    cauchy = np.zeros((6, 2, 2))
    cauchy[:, 1, 1] = -1e5 * (1 + np.array([0.0, 0.3, 0.6, 0.5, 0.45, 0.44]))
    cauchy[:, 0, 0] = -1e5
    fem = Curve("fem", eps, -0.1 * eps, cauchy, 1e5)
    curves = {"fem": fem, "direct": Curve("direct DEM", eps, 0 * eps, cauchy * 1.01, 1e5)}
    curves["twin"] = Curve("direct DEM, relaxed at every step", eps, 0 * eps, cauchy * 1.25, 1e5)
    for name in ("oedometer", "biaxial-drained-lubricated", "biaxial-undrained"):
        case = load_case(name)
        rows = ROWS[case.direct.path](Entry(name, name, tmp_path, case, curves, {}), curves["direct"])
        assert "| 0.99 % (relaxed twin: 20 %) |" in rows[0], rows  # 1 - 1/1.25
