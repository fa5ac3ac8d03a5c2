"""check_tangent on exact and wrong tangents; XDMF export read back; the recorded mean Cauchy stress under shear;
clear errors on bad solver input."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from fem import check_tangent
from fem.boundary import Dirichlet, Pressure, Tie
from fem.discretisation import Discretisation
from fem.errors import BoundaryError, MaterialError, SettingsError
from fem.materials import NeoHookean, Prestressed, SaintVenantKirchhoff
from fem.mesh import rectangle
from fem.output import write_xdmf
from fem.solver import NewtonSettings, Problem, Stepping, solve

RNG = np.random.default_rng(7)
F_SAMPLE = np.eye(2) + 0.25 * RNG.standard_normal((6, 2, 2))


@pytest.mark.parametrize(
    "material",
    [NeoHookean(1.0, 3.0), SaintVenantKirchhoff(lam=1.0, mu=0.5),
     Prestressed(NeoHookean(1.0, 3.0), np.array([[-0.2, 0.05], [0.05, -0.1]]))],
)  # fmt: skip
def test_exact_tangents_pass(material):
    check = check_tangent(material, F_SAMPLE)
    assert check.numeric.shape == (6, 2, 2, 2, 2)
    assert check.max_relative_error < 1e-8  # central differences, step 1e-6: error ~ step^2 + eps/step


class WrongTangent:
    """Neo-Hookean whose tangent has the minor indices swapped (A_iJLk): a plausible bug."""

    def __init__(self):
        self.inner, self.reverts = NeoHookean(1.0, 3.0), 0

    def evaluate(self, F, tangent=True):
        P, A = self.inner.evaluate(F, tangent)
        return P, None if A is None else np.swapaxes(A, 3, 4)

    def commit(self):
        pass

    def revert(self):
        self.reverts += 1


def test_wrong_tangent_is_caught_and_reverts_between_evaluations():
    material = WrongTangent()
    check = check_tangent(material, F_SAMPLE[0])
    assert check.max_relative_error > 1e-2 and not check.passed()
    assert material.reverts == 9  # after the tangent evaluation and each of the 8 perturbations


def test_xdmf_time_series_reads_back(tmp_path, monkeypatch):
    # meshio 5.0's TimeSeriesReader opens the .h5 relative to the working directory.
    monkeypatch.chdir(tmp_path)
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    conditions = [Dirichlet("left", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.1)]
    result = solve(Problem(mesh, NeoHookean(1.0, 2.0), conditions), Stepping(n_steps=3))
    times = [f.load_factor for f in result.fields]
    u = np.stack([f.displacement for f in result.fields])
    fields = {name: np.stack([getattr(f, name) for f in result.fields]) for name in ("cauchy", "F", "P")}
    fields["J"] = np.linalg.det(fields["F"])
    arrays = (mesh.nodes, mesh.elements, mesh.element_type, times, u)
    path = write_xdmf(tmp_path / "run.xdmf", *arrays, fields)
    with meshio.xdmf.TimeSeriesReader(path) as reader:
        _, cells = reader.read_points_cells()
        assert reader.num_steps == 3
        t, point_data, cell_data = reader.read_data(2)
    assert cells[0].type == "quad8" and np.array_equal(cells[0].data, mesh.elements)
    assert t == pytest.approx(1.0)
    np.testing.assert_allclose(point_data["displacement"][:, :2], result.state.displacement, rtol=1e-15)
    for name in ("cauchy", "P"):
        expected = fields[name][-1].reshape(mesh.n_elements, 4, 2, 2).mean(axis=1)
        np.testing.assert_allclose(cell_data[name][0].reshape(-1, 3, 3)[:, :2, :2], expected, rtol=1e-14)
        np.testing.assert_array_equal(cell_data[name][0].reshape(-1, 3, 3)[:, 2, 2], 0.0)
    np.testing.assert_allclose(cell_data["F"][0].reshape(-1, 3, 3)[:, 2, 2], 1.0)
    np.testing.assert_allclose(cell_data["J"][0], fields["J"][-1].reshape(mesh.n_elements, 4).mean(axis=1))
    gauss = write_xdmf(tmp_path / "gauss.xdmf", *arrays, fields, mode="gauss")
    with meshio.xdmf.TimeSeriesReader(gauss) as reader:
        reader.read_points_cells()
        _, _, cell_data = reader.read_data(0)
    assert sorted(cell_data) == sorted([f"{n}_{q}" for n in ("cauchy", "F", "P", "J") for q in range(4)])
    np.testing.assert_allclose(
        cell_data["cauchy_3"][0].reshape(-1, 3, 3)[:, :2, :2], result.fields[0].cauchy[3::4], rtol=1e-14
    )
    with pytest.raises(SettingsError, match=r"gauss_fields\['J'\] has shape \(3, 15\)"):
        write_xdmf(tmp_path / "bad.xdmf", *arrays, {"J": fields["J"][:, :15]})


def _block():
    return rectangle(1.0, 1.0, 2, 2, "Q4")


def test_unknown_sets_name_the_known_ones():
    with pytest.raises(BoundaryError, match=r"unknown node set 'lft'; known node sets: \['bottom', 'bottom-left'"):
        solve(Problem(_block(), NeoHookean(1, 1), (Dirichlet("lft", 0),)))
    with pytest.raises(BoundaryError, match=r"unknown edge set 'side'"):
        solve(Problem(_block(), NeoHookean(1, 1), (Pressure("side", 1.0),)))


def test_contradictory_dirichlet_on_one_dof():
    ok = (Dirichlet("left", 0), Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.01))
    solve(Problem(_block(), NeoHookean(1, 1), ok), Stepping(n_steps=1))  # corner shared with equal values
    bad = (Dirichlet("left", 0), Dirichlet("bottom", 0, 0.1))
    with pytest.raises(BoundaryError, match="contradictory Dirichlet conditions on node 0 component 0"):
        solve(Problem(_block(), NeoHookean(1, 1), bad))
    with pytest.raises(BoundaryError, match="Dirichlet DOFs only"):
        solve(Problem(_block(), NeoHookean(1, 1), (Dirichlet("left", 0), Tie("left", 0))))
    with pytest.raises(BoundaryError, match="component must be 0 \\(x\\) or 1 \\(y\\), got 2"):
        Dirichlet("left", 2)


class WrongShape:
    def evaluate(self, F, tangent=True):
        return np.zeros((len(F), 4)), np.zeros((len(F), 2, 2, 2, 2))

    def commit(self):
        pass

    def revert(self):
        pass


def test_material_with_wrong_output_shape():
    with pytest.raises(MaterialError, match=r"P of shape \(16, 4\), expected \(16, 2, 2\)"):
        solve(Problem(_block(), WrongShape(), (Dirichlet("left", 0),)))


def test_settings_name_the_bad_value():
    with pytest.raises(SettingsError, match="max_iterations must be an integer >= 1, got 0"):
        NewtonSettings(max_iterations=0)
    with pytest.raises(SettingsError, match="predictor must be one of"):
        NewtonSettings(predictor="secant")
    with pytest.raises(SettingsError, match="cut_factor must lie in"):
        Stepping(cut_factor=1.5)
    with pytest.raises(SettingsError, match=r"initial_stress must have shape \(2, 2\), got \(3,\)"):
        Problem(_block(), NeoHookean(1, 1), (), initial_stress=np.zeros(3))


def test_the_recorded_mean_cauchy_stress_is_p_f_transposed_over_j_under_shear():
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    disc = Discretisation(Problem(mesh, NeoHookean(1.0, 2.0), (Dirichlet("bottom", 1), Dirichlet("left", 0))))
    n_gp = mesh.n_gauss_points
    F = np.broadcast_to(np.array([[1.05, 0.2], [-0.03, 0.97]]), (n_gp, 2, 2))
    sigma = np.array([[-1.0, 0.3], [0.3, -0.6]])
    # P = J sigma F^-T for a symmetric sigma: P is not symmetric, and P F (the wrong product) is not J sigma.
    P = np.linalg.det(F)[:, None, None] * sigma @ np.linalg.inv(F).transpose(0, 2, 1)
    np.testing.assert_allclose(disc.mean_cauchy(F, P), sigma, rtol=1e-13, atol=1e-13)
    assert not np.allclose(np.einsum("giJ,gJj->ij", P, F) / n_gp / np.linalg.det(F[0]), sigma)
