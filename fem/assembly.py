"""Vectorised total-Lagrangian kernels over (element, Gauss point) and sparse global assembly.

Global DOF numbering: dof = 2 * node + component. Element arrays put (element, Gauss point) first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy import ndarray

from .elements import edge_shape_functions, exact_rule, gauss_legendre_1d, shape_functions
from .mesh import Mesh

IDENTITY = np.eye(2)
# R t: the outward normal (times the length element) of an edge of tangent t with the body on its left.
ROTATION = np.array([[0.0, 1.0], [-1.0, 0.0]])


def det2(M: ndarray) -> ndarray:
    """Determinants of (..., 2, 2) matrices, closed form."""
    return M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0]


def inv2(M: ndarray) -> ndarray:
    """Inverses of (..., 2, 2) matrices, closed form (no check: callers test det2 first)."""
    inverse = np.empty_like(M)
    inverse[..., 0, 0] = M[..., 1, 1]
    inverse[..., 1, 1] = M[..., 0, 0]
    inverse[..., 0, 1] = -M[..., 0, 1]
    inverse[..., 1, 0] = -M[..., 1, 0]
    return inverse / det2(M)[..., None, None]


def cauchy_from(F: ndarray, P: ndarray) -> ndarray:
    """Cauchy stress sigma = P F^T / J, (n, 2, 2)."""
    return np.einsum("giJ,gjJ->gij", P, F) / det2(F)[:, None, None]


def reference_gradients(mesh: Mesh, points: ndarray) -> tuple[ndarray, ndarray, ndarray]:
    """Shape functions and their reference-configuration gradients at element points.

    Returns N (n_q, n_en), G (n_el, n_q, n_en, 2) = dN_a / dX_I, detJ (n_el, n_q).
    """
    N, dN = shape_functions(mesh.element_type, points)
    X = mesh.nodes[mesh.elements]
    J = np.einsum("eaI,qaj->eqIj", X, dN)
    detJ = det2(J)
    G = np.einsum("qaj,eqjI->eqaI", dN, inv2(J))
    return N, G, detJ


@dataclass
class Assembler:
    """Precomputed geometry and sparsity pattern of one mesh.

    Attributes:
        G: (n_el, n_q, n_en, 2) reference gradients of the shape functions at the Gauss points.
        weights: (n_el, n_q) Gauss weight times det J (reference area per Gauss point).
        element_dofs: (n_el, 2 * n_en) global DOFs of each element, node-major (2a + i).
    """

    mesh: Mesh

    def __post_init__(self):
        mesh = self.mesh
        ref = mesh.reference
        _, self.G, detJ = reference_gradients(mesh, ref.points)
        self.weights = detJ * ref.weights
        self.n_dofs = 2 * mesh.n_nodes
        self.element_dofs = (2 * mesh.elements[:, :, None] + np.arange(2)).reshape(mesh.n_elements, -1)
        n_ed = self.element_dofs.shape[1]
        rows = np.repeat(self.element_dofs, n_ed, axis=1).ravel()
        cols = np.tile(self.element_dofs, (1, n_ed)).ravel()
        keys, self._scatter = np.unique(rows * self.n_dofs + cols, return_inverse=True)
        self._indices = (keys % self.n_dofs).astype(np.int64)
        self._indptr = np.concatenate([[0], np.cumsum(np.bincount(keys // self.n_dofs, minlength=self.n_dofs))])

    @property
    def reference_area(self) -> float:
        return float(self.weights.sum())

    def deformation_gradient(self, u: ndarray) -> ndarray:
        """F = I + Grad u at every Gauss point, (n_gp, 2, 2), from nodal displacements u (n_nodes, 2)."""
        ue = u[self.mesh.elements]
        grad = np.einsum("eai,eqaJ->eqiJ", ue, self.G)
        return (IDENTITY + grad).reshape(-1, 2, 2)

    def internal_force(self, P: ndarray) -> ndarray:
        """f_int[a i] = sum_q P_iJ dN_a/dX_J w, as a flat vector (n_dofs,), from P (n_gp, 2, 2)."""
        Pe = P.reshape(*self.weights.shape, 2, 2)
        fe = np.einsum("eqiJ,eqaJ,eq->eai", Pe, self.G, self.weights)
        return np.bincount(self.element_dofs.ravel(), weights=fe.ravel(), minlength=self.n_dofs)

    def force_noise(self, noise: ndarray) -> ndarray:
        """The spread (n_dofs,) of f_int when every component of P at every Gauss point carries an
        independent error of size noise (n_gp, 2, 2): sqrt(sum_q sum_J (dN_a/dX_J w noise_iJ)^2)."""
        ne = noise.reshape(*self.weights.shape, 2, 2)
        fe = np.einsum("eqiJ,eqaJ,eq->eai", ne**2, self.G**2, self.weights**2)
        return np.sqrt(np.bincount(self.element_dofs.ravel(), weights=fe.ravel(), minlength=self.n_dofs))

    def stiffness(self, A: ndarray) -> sp.csr_matrix:
        """K[a i, b k] = sum_q dN_a/dX_J A_iJkL dN_b/dX_L w, sparse (n_dofs, n_dofs); A (n_gp, 2, 2, 2, 2)."""
        Ae = A.reshape(*self.weights.shape, 2, 2, 2, 2)
        weighted = self.G * self.weights[..., None, None]
        half = np.einsum("eqaJ,eqiJkL->eqaikL", weighted, Ae, optimize=True)
        Ke = np.einsum("eqaikL,eqbL->eaibk", half, self.G, optimize=True)
        data = np.bincount(self._scatter, weights=Ke.ravel(), minlength=len(self._indices))
        return sp.csr_matrix((data, self._indices, self._indptr), shape=(self.n_dofs, self.n_dofs))

    def body_force(self, b: ndarray) -> ndarray:
        """Consistent nodal forces (n_dofs,) of a body force per unit reference area b (n_gp, 2)."""
        be = b.reshape(*self.weights.shape, 2)
        fe = np.einsum("qa,eqi,eq->eai", self.mesh.reference.N, be, self.weights)
        return np.bincount(self.element_dofs.ravel(), weights=fe.ravel(), minlength=self.n_dofs)

    def current_area(self, u: ndarray) -> float:
        """Area of the current configuration, by a rule exact for these polynomials."""
        points, weights = exact_rule(self.mesh.element_type)
        _, dN = shape_functions(self.mesh.element_type, points)
        x = (self.mesh.nodes + u)[self.mesh.elements]
        return float(np.einsum("eq,q->", det2(np.einsum("eai,qaj->eqij", x, dN)), weights))


def _edge_rule(edges: ndarray) -> tuple[ndarray, ndarray, ndarray]:
    """Gauss rule along edges (n_edges, 2|3) exact for their shape functions: weights w (n_q,), N and
    dN/ds (n_q, n_edge_nodes)."""
    s, w = gauss_legendre_1d(edges.shape[1])
    N, dN = edge_shape_functions(edges.shape[1], s)
    return w, N, dN


def _edge_dofs(edges: ndarray) -> ndarray:
    """Global DOFs (n_edges, 2 * n_edge_nodes) of each edge, node-major."""
    return (2 * edges[:, :, None] + np.arange(2)).reshape(len(edges), -1)


def _edge_matrix(mesh: Mesh, edges: ndarray, Ke: ndarray) -> sp.csr_matrix:
    """Sparse (n_dofs, n_dofs) sum of edge matrices Ke (n_edges, n_edge_nodes, 2, n_edge_nodes, 2)."""
    n_dofs = 2 * mesh.n_nodes
    dofs = _edge_dofs(edges)
    n_ed = dofs.shape[1]
    rows = np.repeat(dofs, n_ed, axis=1).ravel()
    cols = np.tile(dofs, (1, n_ed)).ravel()
    return sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(n_dofs, n_dofs))


def pressure_force(mesh: Mesh, edges: ndarray, x: ndarray, pressure: float) -> ndarray:
    """Nodal forces (n_dofs,) of a follower pressure on current edges.

    The traction on the current boundary is -p n (p > 0 pushes into the body); with the edge tangent
    t = dx/ds and the body on the left, n da = R t ds with R = [[0, 1], [-1, 0]].

    Args:
        edges: (n_edges, 2|3) node indices (start, end, middle); x: (n_nodes, 2) current coordinates.
    """
    n_dofs = 2 * mesh.n_nodes
    if len(edges) == 0 or pressure == 0.0:
        return np.zeros(n_dofs)
    w, N, dN = _edge_rule(edges)
    tangent = np.einsum("qa,nai->nqi", dN, x[edges])  # (n_edges, q, 2)
    fe = -pressure * np.einsum("q,qa,ij,nqj->nai", w, N, ROTATION, tangent)
    return np.bincount(_edge_dofs(edges).ravel(), weights=fe.ravel(), minlength=n_dofs)


def pressure_stiffness(mesh: Mesh, edges: ndarray, pressure: float) -> sp.csr_matrix:
    """Load stiffness d f_ext / d u (n_dofs, n_dofs) of a follower pressure, not symmetric in general.

    The forces are linear in x (see ``pressure_force``), so it does not depend on the configuration.
    """
    n_dofs = 2 * mesh.n_nodes
    if len(edges) == 0 or pressure == 0.0:
        return sp.csr_matrix((n_dofs, n_dofs))
    w, N, dN = _edge_rule(edges)
    # The load stiffness of a uniform pressure is the same on every edge in reference parametrisation.
    Ke_edge = -pressure * np.einsum("q,qa,ik,qb->aibk", w, N, ROTATION, dN)
    return _edge_matrix(mesh, edges, np.broadcast_to(Ke_edge, (len(edges), *Ke_edge.shape)))


def _as_complex(v: ndarray) -> ndarray:
    return v[..., 0] + 1j * v[..., 1]


def traction_force(mesh: Mesh, edges: ndarray, x: ndarray, t: ndarray, follower: bool) -> ndarray:
    """Nodal forces (n_dofs,) of a uniform edge traction t (2,) on edges (n_edges, 2|3).

    Dead: f_a = int N_a t dS over the reference edges (x unused). Follower: f_a = int N_a Q dx/ds ds, with
    Q (a rotation times a stretch) mapping the unit reference tangent onto t, so that at x = X it is the
    dead load and it turns and stretches with the edge; x: (n_nodes, 2) current coordinates.
    """
    n_dofs = 2 * mesh.n_nodes
    if len(edges) == 0 or not np.any(t):
        return np.zeros(n_dofs)
    w, N, dN = _edge_rule(edges)
    if follower:
        tangent = np.einsum("qa,nai->nqi", dN, x[edges])
        fe = np.einsum("q,qa,nqik,nqk->nai", w, N, _follower_map(mesh, edges, dN, t), tangent)
    else:
        length = np.linalg.norm(np.einsum("qa,nai->nqi", dN, mesh.nodes[edges]), axis=2)  # dS/ds (n_edges, q)
        fe = np.einsum("q,qa,nq,i->nai", w, N, length, t)
    return np.bincount(_edge_dofs(edges).ravel(), weights=fe.ravel(), minlength=n_dofs)


def traction_stiffness(mesh: Mesh, edges: ndarray, t: ndarray) -> sp.csr_matrix:
    """Load stiffness d f / d u (n_dofs, n_dofs) of a follower traction t (2,); constant (f is linear in x)."""
    n_dofs = 2 * mesh.n_nodes
    if len(edges) == 0 or not np.any(t):
        return sp.csr_matrix((n_dofs, n_dofs))
    w, N, dN = _edge_rule(edges)
    Ke = np.einsum("q,qa,nqik,qb->naibk", w, N, _follower_map(mesh, edges, dN, t), dN)
    return _edge_matrix(mesh, edges, Ke)


def _follower_map(mesh: Mesh, edges: ndarray, dN: ndarray, t: ndarray) -> ndarray:
    """(n_edges, n_q, 2, 2) the rotation-stretch Q = [[a, -b], [b, a]] with Q T = t, T the unit reference
    tangent at each edge point (a + i b = t / T as complex numbers)."""
    T = np.einsum("qa,nai->nqi", dN, mesh.nodes[edges])
    q = _as_complex(t) * np.conj(_as_complex(T)) / np.abs(_as_complex(T))
    return np.stack([np.stack([q.real, -q.imag], -1), np.stack([q.imag, q.real], -1)], -2)
