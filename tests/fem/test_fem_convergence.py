"""Mesh convergence of a manufactured large-deformation Neo-Hookean solution at each element's rate."""

from __future__ import annotations

import numpy as np
import pytest

from fem.assembly import reference_gradients
from fem.boundary import Dirichlet
from fem.elements import TRIANGLES, gauss_rule
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve

MATERIAL = NeoHookean(1.0, 1.0)
AMPLITUDE = 0.1  # max |Grad u| ~ 0.3: a large deformation
SHAPE = np.array([1.0, 0.5])  # u*(X) = AMPLITUDE sin(pi x) sin(pi y) (1, 0.5): zero on the boundary


def exact(X, lam):
    """u* (n, 2), Grad u* (n, 2, 2), second derivatives d2u_k/dX_L dX_J (n, 2, 2, 2)."""
    s, c = np.sin(np.pi * X), np.cos(np.pi * X)
    a = lam * AMPLITUDE
    phi = s[:, 0] * s[:, 1]
    dphi = np.pi * np.column_stack([c[:, 0] * s[:, 1], s[:, 0] * c[:, 1]])
    cross = c[:, 0] * c[:, 1]
    ddphi = np.pi**2 * np.stack([np.stack([-phi, cross], -1), np.stack([cross, -phi], -1)], -2)  # (n, L, J)
    return (
        a * phi[:, None] * SHAPE,
        a * np.einsum("k,nL->nkL", SHAPE, dphi),
        a * np.einsum("k,nLJ->nkLJ", SHAPE, ddphi),
    )


def body_force(X, lam):
    """b = -Div P(F*) = -A_iJkL d2u_k / dX_L dX_J (exact, through the material's own tangent)."""
    _, grad, second = exact(X, lam)
    _, A = MATERIAL.evaluate(np.eye(2) + grad)
    return -np.einsum("niJkL,nkLJ->ni", A, second)


def l2_error(mesh, u):
    """||u_h - u*||_L2 with a 6x6 rule (a triangle's degree-4 rule; exact for the interpolant, accurate for u*)."""
    points, weights = gauss_rule(mesh.element_type, 4 if mesh.element_type in TRIANGLES else 6)
    N, _, detJ = reference_gradients(mesh, points)
    X = np.einsum("qa,eaI->eqI", N, mesh.nodes[mesh.elements]).reshape(-1, 2)
    uh = np.einsum("qa,eai->eqi", N, u[mesh.elements]).reshape(-1, 2)
    w = (detJ * weights).reshape(-1)
    return np.sqrt(np.einsum("n,ni,ni->", w, uh - exact(X, 1.0)[0], uh - exact(X, 1.0)[0]))


# Full integration: 3x3 for the quadratic quadrilaterals; a triangle's default rule is exact for its stiffness.
ORDERS = {"Q4": 2, "Q8": 3, "Q9": 3, "T3": None, "T6": None}


@pytest.mark.parametrize(("element", "rate"), [("Q4", 2.0), ("Q8", 3.0), ("Q9", 3.0), ("T3", 2.0), ("T6", 3.0)])
def test_l2_error_falls_at_the_element_rate(element, rate):
    errors = []
    for n in (4, 8, 16):
        mesh = rectangle(1.0, 1.0, n, n, element, gauss_order=ORDERS[element])
        names = ("left", "right", "bottom", "top")
        conditions = tuple(Dirichlet(name, c) for name in names for c in (0, 1))
        problem = Problem(mesh, MATERIAL, conditions, body_force=body_force)
        result = solve(problem, Stepping(n_steps=2), NewtonSettings(residual_tolerance=1e-12, criterion="residual"))
        errors.append(l2_error(mesh, result.state.displacement))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-3
    assert abs(rates[-1] - rate) < 0.25, (errors, rates)


def _rough_compression(element: str, n: int) -> tuple[float, float]:
    """A unit block squeezed by 30 % between rough platens (Neo-Hookean): the platen force and the bulge of
    the free side at mid-height."""
    mesh = rectangle(1.0, 1.0, n, n, element)
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 0), Dirichlet("top", 1, -0.3))
    settings = NewtonSettings(residual_tolerance=1e-12, criterion="residual", max_iterations=25)
    result = solve(Problem(mesh, MATERIAL, conditions), Stepping(n_steps=6), settings)
    right = mesh.node_sets["right"]
    middle = right[np.argmin(np.abs(mesh.nodes[right, 1] - 0.5))]
    return float(result.history[-1].boundary_forces["top"][1]), float(result.state.displacement[middle, 0])


def test_a_triangle_mesh_and_a_quadrilateral_mesh_of_one_body_agree_at_finite_strain():
    # Measured on 8 x 8 cells: T6 and Q8 differ by 0.12 % in the platen force and 0.25 % in the bulge (the
    # rough corners are singular, so both converge slowly); T3 on the same cells is 4 % and 7 % off.
    force_q8, bulge_q8 = _rough_compression("Q8", 8)
    force_t6, bulge_t6 = _rough_compression("T6", 8)
    assert force_t6 == pytest.approx(force_q8, rel=5e-3)
    assert bulge_t6 == pytest.approx(bulge_q8, rel=5e-3)
    force_t3, _ = _rough_compression("T3", 8)
    assert abs(force_t3 / force_q8 - 1) > 1e-2  # the comparison can tell a linear triangle from a quadratic one
