"""Loads: dead and follower edge tractions, external nodal forces, nodes found by coordinates, Cook's membrane."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from numpy import ndarray
from scipy.optimize import fsolve

from fem.assembly import traction_force, traction_stiffness
from fem.boundary import Dirichlet, Pressure, Traction
from fem.errors import BoundaryError, MeshError, SettingsError
from fem.materials import NeoHookean, SaintVenantKirchhoff
from fem.mesh import Mesh, rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve

MU, LAM = 1.0, 2.0
TIGHT = NewtonSettings(residual_tolerance=1e-13, criterion="residual", max_iterations=25)


def test_dead_traction_on_a_patch_matches_the_closed_form():
    """Tension t per reference length on the right of a block sliding on left and bottom: P = diag(t, 0)."""
    mesh = rectangle(1.0, 1.0, 3, 3, "Q8")
    t = 0.3
    conditions = [Dirichlet("left", 0), Dirichlet("bottom", 1), Traction("right", (t, 0.0))]
    result = solve(Problem(mesh, NeoHookean(MU, LAM), conditions), Stepping(n_steps=3), TIGHT)

    def equations(ab):  # P_xx = t, P_yy = 0 for F = diag(a, b)
        a, b = ab
        log_J = np.log(a * b)
        return [MU * (a - 1 / a) + LAM * log_J / a - t, MU * (b - 1 / b) + LAM * log_J / b]

    a, b = fsolve(equations, [1.2, 0.9], xtol=1e-13)
    fields = result.fields[-1]
    np.testing.assert_allclose(fields.F, np.broadcast_to(np.diag([a, b]), fields.F.shape), atol=1e-10)
    np.testing.assert_allclose(fields.P, np.broadcast_to(np.diag([t, 0.0]), fields.P.shape), atol=1e-10)
    # Dead: the force on the side is t times its reference length, however much it stretched.
    np.testing.assert_allclose(result.history[-1].boundary_forces["left"], [-t, 0.0], atol=1e-10)


def test_dead_traction_in_any_direction_is_balanced_by_the_support():
    mesh = rectangle(2.0, 1.0, 4, 2, "Q8")
    t = np.array([0.05, -0.08])
    conditions = [Dirichlet("left", 0), Dirichlet("left", 1), Traction("right", t)]
    result = solve(Problem(mesh, NeoHookean(MU, LAM), conditions), Stepping(n_steps=2), TIGHT)
    assert abs(result.state.displacement[:, 1]).max() > 0.1  # a large deflection
    np.testing.assert_allclose(result.history[-1].boundary_forces["left"], -t * 1.0, atol=1e-10)
    # A callable t(lam) gives the same as the vector scaled by lam.
    scaled = [Dirichlet("left", 0), Dirichlet("left", 1), Traction("right", lambda lam: t * lam)]
    again = solve(Problem(mesh, NeoHookean(MU, LAM), scaled), Stepping(n_steps=2), TIGHT)
    np.testing.assert_allclose(again.state.displacement, result.state.displacement, atol=1e-14)


def test_follower_traction_normal_to_the_edge_is_a_pressure():
    mesh = rectangle(1.0, 1.0, 3, 3, "Q8")
    p = 0.4
    supports = [Dirichlet("left", 0), Dirichlet("bottom", 1)]
    pressure = solve(
        Problem(mesh, NeoHookean(MU, LAM), [*supports, Pressure("right", increment=p)]), Stepping(n_steps=4), TIGHT
    )
    # The right side's outward normal is +x: t = -p n, turning with the side.
    follower = [*supports, Traction("right", (-p, 0.0), follower=True)]
    traction = solve(Problem(mesh, NeoHookean(MU, LAM), follower), Stepping(n_steps=4), TIGHT)
    np.testing.assert_allclose(traction.state.displacement, pressure.state.displacement, atol=1e-13)
    assert [r.iterations for r in traction.history] == [r.iterations for r in pressure.history]


def test_follower_traction_load_stiffness_is_the_derivative_of_its_forces():
    """Central differences of the nodal forces on curved Q8 edges against the assembled load stiffness."""
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    rng = np.random.default_rng(3)
    edges = mesh.edge_set("top")
    t = np.array([0.3, -0.7])
    x = mesh.nodes + 0.1 * rng.standard_normal(mesh.nodes.shape)  # curved, stretched, rotated edges
    K = traction_stiffness(mesh, edges, t).toarray()
    h = 1e-6
    numeric = np.empty_like(K)
    for dof in range(K.shape[1]):
        dx = np.zeros(K.shape[1])
        dx[dof] = h
        plus = traction_force(mesh, edges, x + dx.reshape(-1, 2), t, follower=True)
        minus = traction_force(mesh, edges, x - dx.reshape(-1, 2), t, follower=True)
        numeric[:, dof] = (plus - minus) / (2 * h)
    assert np.abs(K).max() > 0.1
    np.testing.assert_allclose(K, numeric, atol=1e-9)
    # At the reference configuration the follower load is the dead one.
    np.testing.assert_allclose(
        traction_force(mesh, edges, mesh.nodes, t, follower=True),
        traction_force(mesh, edges, mesh.nodes, t, follower=False),
        atol=1e-15,
    )


def test_follower_shear_keeps_quadratic_convergence():
    mesh = rectangle(1.0, 1.0, 3, 3, "Q8")
    conditions = [Dirichlet("bottom", 0), Dirichlet("bottom", 1), Traction("top", (0.25, 0.0), follower=True)]
    result = solve(Problem(mesh, NeoHookean(MU, LAM), conditions), Stepping(n_steps=3), TIGHT)
    ratios = [
        np.log(b) / np.log(a)
        for record in result.history
        for a, b in pairwise(record.residuals[1:])
        if a < 1e-3 and b > 1e-12
    ]
    assert ratios and 1.7 < min(ratios), ratios
    dead = [Dirichlet("bottom", 0), Dirichlet("bottom", 1), Traction("top", (0.25, 0.0))]
    reference = solve(Problem(mesh, NeoHookean(MU, LAM), dead), Stepping(n_steps=3), TIGHT)
    # The follower load turns with the sheared top: the solutions differ measurably.
    assert np.abs(result.state.displacement - reference.state.displacement).max() > 1e-3


def cook_geometry(xi: ndarray, eta: ndarray) -> ndarray:
    """Cook's tapered panel, corners (0, 0), (48, 44), (48, 60), (0, 44), from the unit square (n, 2)."""
    return np.column_stack([48.0 * xi, 44.0 * xi * (1 - eta) + (44.0 + 16.0 * xi) * eta])


def cook_membrane(n: int, element: str = "Q8") -> Mesh:
    """Cook's panel meshed by n x n elements (straight sides: the map is affine along grid lines)."""
    square = rectangle(1.0, 1.0, n, n, element)
    return Mesh(cook_geometry(*square.nodes.T), square.elements, element, square.node_sets, square.edge_sets)


def test_cooks_membrane_tip_displacement_converges_to_the_reference_value():
    """Cook's membrane with a dead shear traction, plane strain, E = 1, nu = 1/3, total load 1 on the free
    end. Reference: very fine quadratic meshes of Calculix, Code_Aster and Elmer give 32.20-32.28 mm for
    E = 70 MPa and a traction of 6.25 MPa (100 N/mm; the solids4foam cooksMembrane tutorial, table from
    CoFEA), that is 22.54-22.60 here. The load is 1e-4 of it so that finite strain changes nothing visible."""
    load = 1e-4
    tips = []
    for n in (2, 4, 8, 16):
        mesh = cook_membrane(n)
        tip = mesh.nodes_at(x=48.0, y=60.0)
        assert len(tip) == 1
        conditions = [Dirichlet("left", 0), Dirichlet("left", 1), Traction("right", (0.0, load / 16.0))]
        # At 1e-4 of the load the stress cancels to round-off near 1e-11 of the residual: 1e-9 is converged.
        settings = NewtonSettings(residual_tolerance=1e-9, criterion="residual")
        result = solve(Problem(mesh, SaintVenantKirchhoff(E=1.0, nu=1 / 3), conditions), Stepping(n_steps=1), settings)
        tips.append(result.state.displacement[tip[0], 1] / load)
    errors = np.abs(np.array(tips) - 22.57)
    assert np.all(np.diff(tips) > 0), tips  # monotonic from below
    assert np.all(errors[1:] < errors[:-1]) and errors[-1] < 0.005 * 22.57, tips


def _independent_plane_stress_q4(n: int, E: float, nu: float) -> float:
    """Tip deflection of Cook's membrane (total shear 1) by a separate small-strain plane-stress Q4 code
    (2x2 Gauss, lumped edge load), sharing nothing with fem but the geometry."""
    D = E / (1 - nu**2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    xi, eta = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    nodes = cook_geometry(xi.ravel(), eta.ravel())
    grid = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    elements = [[grid[j, i], grid[j, i + 1], grid[j + 1, i + 1], grid[j + 1, i]] for j in range(n) for i in range(n)]
    g = 1 / np.sqrt(3)
    K = np.zeros((2 * len(nodes), 2 * len(nodes)))
    for element in elements:
        Ke = np.zeros((8, 8))
        for s, t in ((-g, -g), (g, -g), (g, g), (-g, g)):
            dN = 0.25 * np.array([[-(1 - t), 1 - t, 1 + t, -(1 + t)], [-(1 - s), -(1 + s), 1 + s, 1 - s]])
            J = dN @ nodes[element]
            dNx = np.linalg.solve(J, dN)
            B = np.zeros((3, 8))
            B[0, 0::2], B[1, 1::2], B[2, 0::2], B[2, 1::2] = dNx[0], dNx[1], dNx[1], dNx[0]
            Ke += B.T @ D @ B * np.linalg.det(J)
        dofs = np.ravel(np.column_stack([2 * np.array(element), 2 * np.array(element) + 1]))
        K[np.ix_(dofs, dofs)] += Ke
    f = np.zeros(len(K))
    for a, b in pairwise(grid[:, n]):
        f[[2 * a + 1, 2 * b + 1]] += 0.5 * np.linalg.norm(nodes[b] - nodes[a]) / 16.0
    free = np.setdiff1d(np.arange(len(K)), np.ravel(np.column_stack([2 * grid[:, 0], 2 * grid[:, 0] + 1])))
    u = np.zeros(len(K))
    u[free] = np.linalg.solve(K[np.ix_(free, free)], f[free])
    return float(u[2 * grid[n, n] + 1])


def test_cooks_membrane_in_plane_stress_matches_an_independent_code():
    """Plane stress E = 1, nu = 1/3 is plane strain with E = 0.9375, nu = 1/4 (E' = E / (1 - nu^2),
    nu' = nu / (1 - nu)). Both codes converge to about 25.2 (fem's Q8 16 x 16: 25.13), not to the 23.96
    often quoted for this load case: the setup here (clamped x = 0, total shear 1 on x = 48) is checked
    by the independent code, and the plane-strain test above meets its reference."""
    load = 1e-4
    for n in (4, 8):
        mesh = cook_membrane(n, "Q4")
        conditions = [Dirichlet("left", 0), Dirichlet("left", 1), Traction("right", (0.0, load / 16.0))]
        material = SaintVenantKirchhoff(E=0.9375, nu=0.25)
        settings = NewtonSettings(residual_tolerance=1e-9, criterion="residual")
        result = solve(Problem(mesh, material, conditions), Stepping(n_steps=1), settings)
        tip = result.state.displacement[mesh.nodes_at(x=48.0, y=60.0)[0], 1] / load
        assert tip == pytest.approx(_independent_plane_stress_q4(n, 1.0, 1 / 3), rel=2e-4)


def test_nodal_forces_equal_the_consistent_forces_of_a_traction():
    """On Q4 edges a uniform dead traction t gives t h / 2 at the ends of each edge: the same solve."""
    mesh = rectangle(1.0, 1.0, 3, 3, "Q4")
    t = np.array([0.2, 0.05])
    supports = [Dirichlet("left", 0), Dirichlet("left", 1)]
    traction = solve(Problem(mesh, NeoHookean(MU, LAM), [*supports, Traction("right", t)]), Stepping(n_steps=2), TIGHT)
    forces = np.zeros((mesh.n_nodes, 2))
    for start, end in mesh.edge_set("right"):
        forces[[start, end]] += 0.5 * t * np.linalg.norm(mesh.nodes[end] - mesh.nodes[start])
    array = solve(Problem(mesh, NeoHookean(MU, LAM), supports, nodal_forces=forces), Stepping(n_steps=2), TIGHT)
    np.testing.assert_allclose(array.state.displacement, traction.state.displacement, atol=1e-12)
    # Scaled by lam: the first step carries half of it.
    np.testing.assert_allclose(array.history[0].boundary_forces["left"], -0.5 * t, atol=1e-10)
    called = Problem(mesh, NeoHookean(MU, LAM), supports, nodal_forces=lambda lam: lam**2 * forces)
    quadratic = solve(called, Stepping(n_steps=2), TIGHT)
    np.testing.assert_allclose(quadratic.history[0].boundary_forces["left"], -0.25 * t, atol=1e-10)
    np.testing.assert_allclose(quadratic.state.displacement, traction.state.displacement, atol=1e-12)
    with pytest.raises(SettingsError, match=r"nodal_forces must have shape \(16, 2\), got \(16,\)"):
        Problem(mesh, NeoHookean(MU, LAM), supports, nodal_forces=np.zeros(16))


def test_nodes_found_by_coordinates_make_a_named_set():
    mesh = rectangle(2.0, 1.0, 4, 2, "Q8")
    corner = mesh.nodes_at(x=2.0, y=1.0)
    np.testing.assert_array_equal(corner, mesh.node_set("top-right"))
    np.testing.assert_array_equal(mesh.nodes_at(y=0.0), mesh.node_set("bottom"))
    middle = mesh.find_nodes(lambda X: np.isclose(X[:, 0], 1.0))
    assert len(middle) == 5 and np.allclose(mesh.nodes[middle, 0], 1.0)
    with_set = mesh.with_node_set("middle", middle)
    assert "middle" not in mesh.node_sets and list(with_set.node_set("middle")) == list(middle)
    # A Dirichlet condition on the new set: the middle line stays put in x.
    conditions = [
        Dirichlet("middle", 0),
        Dirichlet("bottom", 1),
        Traction("right", (0.1, 0.0)),
        Traction("left", (-0.1, 0.0)),
    ]
    result = solve(Problem(with_set, NeoHookean(MU, LAM), conditions), Stepping(n_steps=1), TIGHT)
    np.testing.assert_array_equal(result.state.displacement[middle, 0], 0.0)
    assert result.state.displacement[corner[0], 0] > 0.02
    with pytest.raises(MeshError, match="needs x, y or both"):
        mesh.nodes_at()
    with pytest.raises(MeshError, match="boolean array of shape"):
        mesh.find_nodes(lambda X: X[:, 0])
    with pytest.raises(BoundaryError, match=r"t must be a finite \(2,\) vector"):
        Traction("right", (1.0, 2.0, 3.0))
