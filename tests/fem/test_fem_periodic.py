"""Periodic sides: an anisotropic material deforms homogeneously between them, not between walls."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from fem import check_tangent
from fem.assembly import Assembler
from fem.boundary import Dirichlet, IsochoricSide, LinearConstraint, Periodic, Pressure, compile_conditions
from fem.errors import BoundaryError
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve

I2 = np.eye(2)
# e_x (x) e_y + e_y (x) e_x: the shear part the coupling term acts on.
SHEAR = np.array([[0.0, 1.0], [1.0, 0.0]])
TIGHT = NewtonSettings(residual_tolerance=1e-12, criterion="residual", max_iterations=25)


@dataclass(frozen=True)
class CoupledKirchhoff:
    """Saint Venant-Kirchhoff plus beta tr(E) (E : SHEAR): a volume change brings a shear stress, as
    the fabric of a granular REV does (its sigma_xy grows under F_xy = 0 compression)."""

    lam: float = 2.0
    mu: float = 1.0
    beta: float = 0.4

    def evaluate(self, F, tangent=True):
        E = 0.5 * (np.einsum("gkI,gkJ->gIJ", F, F) - I2)
        trace = np.trace(E, axis1=1, axis2=2)[:, None, None]
        shear = np.einsum("gIJ,IJ->g", E, SHEAR)[:, None, None]
        S = self.lam * trace * I2 + 2 * self.mu * E + self.beta * (shear * I2 + trace * SHEAR)
        P = F @ S
        if not tangent:
            return P, None
        C = self.lam * np.einsum("MJ,NL->MJNL", I2, I2) + self.mu * (
            np.einsum("MN,JL->MJNL", I2, I2) + np.einsum("ML,JN->MJNL", I2, I2)
        )
        C = C + self.beta * (np.einsum("MJ,NL->MJNL", I2, SHEAR) + np.einsum("MJ,NL->MJNL", SHEAR, I2))
        A = np.einsum("ik,gJL->giJkL", I2, S) + np.einsum("giM,MJNL,gkN->giJkL", F, C, F)
        return P, A

    def commit(self):
        """Stateless."""

    def revert(self):
        """Stateless."""


def test_coupled_material_tangent_is_its_derivative():
    F = np.array([[[1.05, 0.02], [-0.01, 0.93]]])
    assert check_tangent(CoupledKirchhoff(), F).max_relative_error < 1e-7


def _undrained(sides: str, axial_strain: float = 0.05):
    """A unit square compressed isochorically: sides 'periodic' (a periodic pair stretched out) or
    'walls' (the quarter with symmetry: u_x = 0 on the right, the left wall moved out)."""
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    conditions = [Dirichlet("bottom", 1), Dirichlet("top", 1, -axial_strain)]
    stretch = IsochoricSide(axial_strain, 1.0, 1.0, 1.0)
    if sides == "periodic":
        conditions += [Periodic("left", "right", (stretch, 0.0)), Dirichlet("bottom-left", 0)]
    else:
        conditions += [Dirichlet("right", 0), Dirichlet("left", 0, IsochoricSide(axial_strain, 1.0, 1.0, -1.0))]
    return mesh, solve(Problem(mesh, CoupledKirchhoff(), conditions), Stepping(n_steps=4), TIGHT)


def test_periodic_sides_let_an_anisotropic_sample_shear_homogeneously():
    mesh, result = _undrained("periodic")
    F = result.fields[-1].F
    np.testing.assert_allclose(F, np.broadcast_to(F[0], F.shape), atol=1e-12)  # homogeneous
    assert abs(F[0, 0, 1]) > 1e-3  # it shears ...
    np.testing.assert_allclose(F[0, 1, 0], 0.0, atol=1e-14)  # ... along the platens only
    np.testing.assert_allclose(F[0, 1, 1], 0.95, atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(F), 1.0, atol=1e-13)  # isochoric at every point
    np.testing.assert_allclose(result.fields[-1].cauchy[:, 0, 1], 0.0, atol=1e-10)  # shear-free platens
    np.testing.assert_allclose(Assembler(mesh).current_area(result.fields[-1].displacement), 1.0, rtol=1e-13)


def test_periodic_sides_under_pressure_hold_the_lateral_stress_while_shearing():
    """Drained: the pair's stretch is free and the pressure on both sides loads it (offset None)."""
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    p = 0.2
    conditions = [
        Dirichlet("bottom", 1),
        Dirichlet("top", 1, -0.05),
        Periodic("left", "right", (None, 0.0)),
        Pressure("left", increment=p),
        Pressure("right", increment=p),
        Dirichlet("bottom-left", 0),
    ]
    result = solve(Problem(mesh, CoupledKirchhoff(), conditions), Stepping(n_steps=4), TIGHT)
    fields = result.fields[-1]
    np.testing.assert_allclose(fields.F, np.broadcast_to(fields.F[0], fields.F.shape), atol=1e-12)
    assert abs(fields.F[0, 0, 1]) > 1e-3  # sheared
    np.testing.assert_allclose(fields.cauchy[:, 0, 0], -p, atol=1e-10)  # the lateral stress, tilted sides
    np.testing.assert_allclose(fields.cauchy[:, 0, 1], 0.0, atol=1e-10)


def test_walls_make_the_same_sample_heterogeneous():
    _, result = _undrained("walls")
    F = result.fields[-1].F
    # Shear-free walls cannot shear as a whole: the points differ by ~2 % of the strain (1e-12 between periodic sides).
    assert np.abs(F - F.mean(axis=0)).max() > 3e-4


def test_a_pinned_dof_converges_on_a_free_floating_specimen():
    """Pressure on both sides, platens free to slide: one LinearConstraint (rhs 0) removes the
    rigid translation; its C u is round-off, which the constraint test must accept."""
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    corner = int(mesh.node_set("bottom-left")[0])
    conditions = [
        Dirichlet("bottom", 1),
        Dirichlet("top", 1, -0.05),
        Pressure("left", initial=0.0, increment=0.1),
        Pressure("right", initial=0.0, increment=0.1),
        LinearConstraint(((corner, 0, 1.0),)),
    ]
    result = solve(Problem(mesh, NeoHookean(1.0, 2.0), conditions), Stepping(n_steps=3), TIGHT)
    assert len(result.history) == 3
    u = result.state.displacement
    assert u[corner, 0] == pytest.approx(0.0, abs=1e-15)
    F = result.fields[-1].F
    np.testing.assert_allclose(F, np.broadcast_to(F[0], F.shape), atol=1e-12)  # homogeneous, widened
    assert F[0, 0, 0] > 1.001 and abs(F[0, 0, 1]) < 1e-12


def test_periodic_sets_must_be_congruent_and_agree_with_dirichlet():
    mesh = rectangle(1.0, 2.0, 2, 4, "Q8")
    with pytest.raises(BoundaryError, match="'left' has 9 nodes and 'top' 5"):
        compile_conditions(mesh, [Periodic("left", "top")])
    with pytest.raises(BoundaryError, match="contradict its offset in component 1"):
        compile_conditions(mesh, [Dirichlet("top", 1, -0.1), Dirichlet("bottom", 1), Periodic("bottom", "top")])
    with pytest.raises(BoundaryError, match="expected two sets"):
        Periodic("left", "left")
    # Both corner pairs prescribed alike: no equation there, one per other pair and component.
    compiled = compile_conditions(mesh, [Dirichlet("bottom", 1), Dirichlet("top", 1), Periodic("left", "right")])
    assert compiled.C.shape[0] == 9 + 7
