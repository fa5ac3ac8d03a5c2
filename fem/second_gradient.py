"""A local second-gradient regularisation: the micro-gradient field, its elastic double stress, and the
weak link v = Grad u (docs/theory/second-gradient.md).

The mixed element: displacement u on the quadratic element (Q8, Q9, T6), a micro-gradient v_iJ on the
corner nodes (bilinear on quadrilaterals, linear on triangles: the element's corner functions on its own
geometry), and Lagrange multipliers lambda_iJ constant per element enforcing, element by element,

    (1 / A_e) int_e (Grad u - v) dA = 0                    (4 equations per element, linear in u and v).

Total Lagrangian: v approximates Grad_X u = F - I, its gradient is taken in the reference configuration,
and the second-gradient law is elastic and isotropic with one modulus D,

    Sigma_iJK = D dv_iJ / dX_K,      internal virtual work  int_0 Sigma_iJK d(delta v_iJ)/dX_K dA,

a stiffness block on v that does not depend on the state. Optionally (``penalty`` rho > 0) the link is
augmented by rho/2 int_0 |Grad u - v|^2 dA, pointwise at the Gauss points: zero where v = Grad u (the
model is unchanged), it ties the Gauss points of an element to v one by one, where the multipliers tie
only the element's mean (docs/theory/second-gradient.md: the split of softening Gauss points). The
first-gradient stress P keeps coming from the material, evaluated at F = I + Grad u only.

Micro-gradient unknowns are numbered 4 c + 2 i + J for the compact corner index c (``MicroGradient.corners``
lists the mesh node of each) and the component v_iJ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy import ndarray

from .assembly import Assembler, inv2
from .elements import CORNERS, shape_functions
from .errors import SettingsError
from .mesh import Mesh

__all__ = ["KINDS", "LINEAR_PARTNER", "NO_REGULARISATION", "MicroGradient", "Regularisation"]

KINDS = ("none", "second-gradient")
# The corner element of v on each quadratic element of u (the same parametric corners).
LINEAR_PARTNER = {"Q8": "Q4", "Q9": "Q4", "T6": "T3"}
COMPONENTS = 4  # v_00, v_01, v_10, v_11


@dataclass(frozen=True)
class Regularisation:
    """The regularisation of a Problem.

    Attributes:
        kind: "none" (the plain element, bitwise) or "second-gradient" (the mixed element).
        modulus: D of the isotropic elastic second-gradient law, in stress x length^2 (the mesh's lengths);
            it sets the internal length l = sqrt(D / |H|) of a material softening with modulus H and the
            width of a one-dimensional band, 2 pi l. Ignored with kind "none".
        penalty: rho of the augmented link, in stress units (0: the multipliers alone). Ignored with "none".
    """

    kind: str = "none"
    modulus: float = 0.0
    penalty: float = 0.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise SettingsError(f"regularisation kind = {self.kind!r}: expected one of {', '.join(KINDS)}")
        modulus = float(self.modulus) if isinstance(self.modulus, (int, float)) else float("nan")
        if not np.isfinite(modulus) or modulus < 0 or (self.kind == "second-gradient" and modulus == 0):
            expected = "finite and > 0" if self.kind == "second-gradient" else "finite and >= 0"
            raise SettingsError(f"regularisation modulus = {self.modulus!r}: expected {expected}")
        object.__setattr__(self, "modulus", modulus)
        penalty = float(self.penalty) if isinstance(self.penalty, (int, float)) else float("nan")
        if not np.isfinite(penalty) or penalty < 0:
            raise SettingsError(f"regularisation penalty = {self.penalty!r}: expected finite and >= 0")
        object.__setattr__(self, "penalty", penalty)

    @property
    def active(self) -> bool:
        return self.kind != "none"

    def internal_length(self, softening_modulus: float) -> float:
        """l = sqrt(D / |H|) for a softening modulus H (stress units, H < 0)."""
        return float(np.sqrt(self.modulus / abs(softening_modulus)))

    def band_width(self, softening_modulus: float) -> float:
        """The one-dimensional band width 2 pi sqrt(D / |H|) (the loading zone, for |H| << the elastic modulus)."""
        return 2 * np.pi * self.internal_length(softening_modulus)

    def check(self, mesh: Mesh) -> None:
        """Raise SettingsError unless the mesh's element can carry this regularisation (any, with "none")."""
        if self.active and mesh.element_type not in LINEAR_PARTNER:
            raise SettingsError(
                f"regularisation kind = {self.kind!r} on {mesh.element_type} elements: expected a quadratic "
                f"element, one of {', '.join(LINEAR_PARTNER)}"
            )

    def field(self, mesh: Mesh, assembler: Assembler) -> MicroGradient | None:
        """The micro-gradient field of this regularisation on a mesh (None with kind "none")."""
        self.check(mesh)
        return MicroGradient(mesh, assembler, self.modulus, self.penalty) if self.active else None


NO_REGULARISATION = Regularisation()


class MicroGradient:
    """The micro-gradient field v on the corner nodes of a quadratic mesh, and its kernels.

    Attributes:
        corners: (n_c,) mesh node of each corner unknown; n_v = 4 n_c unknowns.
        element_corners: (n_el, n_cn) compact corner index of each element's corners.
        N: (n_q, n_cn) corner functions at the Gauss points; G: (n_el, n_q, n_cn, 2) their gradients dN/dX
            on the element's own (quadratic) geometry; weights: (n_el, n_q) as the Assembler's.
        modulus: D; penalty: rho of the augmented link (0: none).
    """

    def __init__(self, mesh: Mesh, assembler: Assembler, modulus: float, penalty: float = 0.0):
        self.mesh, self.modulus, self.penalty = mesh, float(modulus), float(penalty)
        n_cn = CORNERS[mesh.element_type]
        corner_nodes = mesh.elements[:, :n_cn]
        self.corners, self.element_corners = np.unique(corner_nodes, return_inverse=True)
        self.element_corners = self.element_corners.reshape(corner_nodes.shape)
        self.n_v = COMPONENTS * len(self.corners)
        points = mesh.reference.points
        self.N, dN_corner = shape_functions(LINEAR_PARTNER[mesh.element_type], points)
        _, dN = shape_functions(mesh.element_type, points)
        J = np.einsum("eaI,qaj->eqIj", mesh.nodes[mesh.elements], dN)  # the quadratic element's geometry
        self.G = np.einsum("qcj,eqjI->eqcI", dN_corner, inv2(J))
        self.weights = assembler.weights
        self.assembler = assembler
        self._stiffness = self._assemble_stiffness()
        self._penalty_stiffness: sp.csr_matrix | None = None  # built on first use (it needs n_u)

    @property
    def element_dofs(self) -> ndarray:
        """(n_el, 4 n_cn) the micro-gradient unknowns of each element, corner-major (4 c + 2 i + J)."""
        return (COMPONENTS * self.element_corners[:, :, None] + np.arange(COMPONENTS)).reshape(len(self.weights), -1)

    def _assemble_stiffness(self) -> sp.csr_matrix:
        """K_v (n_v, n_v) = D int dN_c/dX_K dN_d/dX_K dA, once per component v_iJ (block diagonal in iJ)."""
        Le = self.modulus * np.einsum("eqcK,eqdK,eq->ecd", self.G, self.G, self.weights)
        n_cn = self.element_corners.shape[1]
        Ke = np.einsum("ecd,mn->ecmdn", Le, np.eye(COMPONENTS)).reshape(len(Le), COMPONENTS * n_cn, -1)
        dofs = self.element_dofs
        rows = np.repeat(dofs, dofs.shape[1], axis=1).ravel()
        cols = np.tile(dofs, (1, dofs.shape[1])).ravel()
        return sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(self.n_v, self.n_v))

    def stiffness(self) -> sp.csr_matrix:
        """The constant stiffness block of the double stress on v, (n_v, n_v)."""
        return self._stiffness

    def force(self, v: ndarray) -> ndarray:
        """The internal generalised forces (n_v,) of the double stress, int Sigma_iJK d(delta v_iJ)/dX_K dA."""
        return self._stiffness @ v

    def force_scale(self, v: ndarray) -> float:
        """max_n K_nn |v|: the size of the forces a v of that size makes (n_v,), for round-off tests."""
        return float(self._stiffness.diagonal().max() * np.linalg.norm(v))

    def constraint(self, n_u: int) -> sp.csr_matrix:
        """The rows (4 n_el, n_u + n_v) of the weak link, one per element and component iJ:
        (1 / A_e) int_e (Grad u - v)_iJ dA, over the unknowns [u (n_u,), v (n_v,)] (u: dof 2 a + i)."""
        n_el, _, n_en, _ = self.assembler.G.shape
        area = self.weights.sum(axis=1)  # (n_el,)
        wu = np.einsum("eqaJ,eq->eaJ", self.assembler.G, self.weights) / area[:, None, None]
        wv = np.einsum("qc,eq->ec", self.N, self.weights) / area[:, None]
        element_rows = (COMPONENTS * np.arange(n_el))[:, None, None]
        # u part: row (e, 2 i + J), column 2 a + i, value wu[e, a, J].
        i, J = np.meshgrid(np.arange(2), np.arange(2), indexing="ij")
        rows_u = np.broadcast_to(element_rows[..., None] + 2 * i + J, (n_el, n_en, 2, 2))
        cols_u = np.broadcast_to((2 * self.mesh.elements)[:, :, None, None] + i, (n_el, n_en, 2, 2))
        vals_u = np.broadcast_to(wu[:, :, None, :], (n_el, n_en, 2, 2))
        # v part: row (e, m), column n_u + 4 c + m, value -wv[e, c].
        m = np.arange(COMPONENTS)
        n_cn = self.element_corners.shape[1]
        rows_v = np.broadcast_to(element_rows + m, (n_el, n_cn, COMPONENTS))
        cols_v = n_u + COMPONENTS * self.element_corners[:, :, None] + m
        vals_v = np.broadcast_to(-wv[:, :, None], (n_el, n_cn, COMPONENTS))
        rows = np.concatenate([rows_u.ravel(), rows_v.ravel()])
        cols = np.concatenate([cols_u.ravel(), cols_v.ravel()])
        vals = np.concatenate([vals_u.ravel(), vals_v.ravel()])
        return sp.csr_matrix((vals, (rows, cols)), shape=(COMPONENTS * n_el, n_u + self.n_v))

    def pointwise_link(self, n_u: int) -> sp.csr_matrix:
        """The operator (4 n_gp, n_u + n_v) of Grad u - v at every Gauss point, row 4 g + 2 i + J."""
        n_el, n_q, n_en, _ = self.assembler.G.shape
        n_cn = self.element_corners.shape[1]
        row = (COMPONENTS * np.arange(n_el * n_q)).reshape(n_el, n_q, 1, 1, 1)
        i, J = np.arange(2).reshape(1, 1, 1, 2, 1), np.arange(2).reshape(1, 1, 1, 1, 2)
        shape_u, shape_v = (n_el, n_q, n_en, 2, 2), (n_el, n_q, n_cn, 2, 2)
        rows_u = np.broadcast_to(row + 2 * i + J, shape_u)
        cols_u = np.broadcast_to((2 * self.mesh.elements)[:, None, :, None, None] + i, shape_u)
        vals_u = np.broadcast_to(self.assembler.G[:, :, :, None, :], shape_u)  # dN_a/dX_J
        rows_v = np.broadcast_to(row + 2 * i + J, shape_v)
        cols_v = np.broadcast_to(n_u + COMPONENTS * self.element_corners[:, None, :, None, None] + 2 * i + J, shape_v)
        vals_v = np.broadcast_to(-self.N[None, :, :, None, None], shape_v)
        rows = np.concatenate([rows_u.ravel(), rows_v.ravel()])
        cols = np.concatenate([cols_u.ravel(), cols_v.ravel()])
        vals = np.concatenate([vals_u.ravel(), vals_v.ravel()])
        return sp.csr_matrix((vals, (rows, cols)), shape=(COMPONENTS * n_el * n_q, n_u + self.n_v))

    def penalty_stiffness(self, n_u: int) -> sp.csr_matrix | None:
        """rho int_0 L^T L dA (n_u + n_v, n_u + n_v), L the pointwise link: the augmented link's constant
        stiffness over u and v; None without a penalty."""
        if not self.penalty:
            return None
        if self._penalty_stiffness is None:
            L = self.pointwise_link(n_u)
            weights = sp.diags(np.repeat(self.penalty * self.weights.reshape(-1), COMPONENTS))
            self._penalty_stiffness = (L.T @ weights @ L).tocsr()
        return self._penalty_stiffness

    def values(self, v: ndarray) -> ndarray:
        """v_iJ at the Gauss points, (n_gp, 2, 2), from the unknowns v (n_v,)."""
        ve = v.reshape(-1, 2, 2)[self.element_corners]  # (n_el, n_cn, 2, 2)
        return np.einsum("qc,eciJ->eqiJ", self.N, ve).reshape(-1, 2, 2)

    def gradient(self, v: ndarray) -> ndarray:
        """dv_iJ/dX_K at the Gauss points, (n_gp, 2, 2, 2), from the unknowns v (n_v,)."""
        ve = v.reshape(-1, 2, 2)[self.element_corners]
        return np.einsum("eqcK,eciJ->eqiJK", self.G, ve).reshape(-1, 2, 2, 2)

    def double_stress(self, v: ndarray) -> ndarray:
        """Sigma_iJK = D dv_iJ/dX_K at the Gauss points, (n_gp, 2, 2, 2)."""
        return self.modulus * self.gradient(v)

    def link_residual(self, u: ndarray, v: ndarray) -> ndarray:
        """Grad u - v at the Gauss points, (n_gp, 2, 2) (zero where the weak link holds pointwise)."""
        return self.assembler.deformation_gradient(u.reshape(-1, 2)) - np.eye(2) - self.values(v)
