"""Isoparametric quadrilaterals Q4, Q8 (serendipity), Q9 (Lagrange), triangles T3, T6, and their edges.

Node order (the gmsh / VTK / meshio order). Quadrilaterals in reference coordinates (xi, eta) in [-1, 1]^2,
triangles in (xi, eta) with xi, eta >= 0, xi + eta <= 1:

    Q4: 0 (-1,-1), 1 (1,-1), 2 (1,1), 3 (-1,1)                        counter-clockwise corners
    Q8: corners as Q4, then mid-sides 4 (0,-1), 5 (1,0), 6 (0,1), 7 (-1,0)
    Q9: as Q8, then the centre 8 (0,0)
    T3: 0 (0,0), 1 (1,0), 2 (0,1)                                      counter-clockwise corners
    T6: corners as T3, then mid-sides 3 (1/2,0), 4 (1/2,1/2), 5 (0,1/2)

Edges have 2 nodes (Q4, T3) or 3 nodes (Q8, Q9, T6) ordered (start, end, middle), oriented so that the body
lies to the left of the direction start -> end (counter-clockwise around the body).

Integration: a quadrilateral's order is its Gauss points per direction (order**2 points); a triangle's order
is the polynomial degree its rule integrates exactly: 1 (one point, T3's default), 2 (three points, T6's
default), 4 (six points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy import ndarray

from .errors import SettingsError

REFERENCE_NODES = {
    "Q4": np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float),
    "Q8": np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [0, -1], [1, 0], [0, 1], [-1, 0]], dtype=float),
    "Q9": np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [0, -1], [1, 0], [0, 1], [-1, 0], [0, 0]], dtype=float),
    "T3": np.array([[0, 0], [1, 0], [0, 1]], dtype=float),
    "T6": np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5]], dtype=float),
}
TRIANGLES = ("T3", "T6")
ELEMENT_TYPES = tuple(REFERENCE_NODES)
NODES_PER_ELEMENT = {name: len(xi) for name, xi in REFERENCE_NODES.items()}
NODES_PER_EDGE = {"Q4": 2, "Q8": 3, "Q9": 3, "T3": 2, "T6": 3}
# Default integration: the paper's Q8 uses 2x2 points; Q9 is fully integrated by 3x3; T3's strain is
# constant (one point); T6's 3-point rule is exact for its stiffness on straight-sided triangles.
DEFAULT_GAUSS_ORDER = {"Q4": 2, "Q8": 2, "Q9": 3, "T3": 1, "T6": 2}
# Local node indices of the element edges, ordered (start, end, middle), counter-clockwise.
ELEMENT_EDGES = {
    "Q4": np.array([[0, 1], [1, 2], [2, 3], [3, 0]]),
    "Q8": np.array([[0, 1, 4], [1, 2, 5], [2, 3, 6], [3, 0, 7]]),
    "Q9": np.array([[0, 1, 4], [1, 2, 5], [2, 3, 6], [3, 0, 7]]),
    "T3": np.array([[0, 1], [1, 2], [2, 0]]),
    "T6": np.array([[0, 1, 3], [1, 2, 4], [2, 0, 5]]),
}
CORNERS = {name: len(edges) for name, edges in ELEMENT_EDGES.items()}
# Symmetric rules on the reference triangle (area 1/2), by the degree they integrate exactly: the centroid;
# the three points of Strang and Fix; the six points of degree 4 (Dunavant).
_A, _B = 0.445948490915965, 0.091576213509771
TRIANGLE_RULES = {
    1: (np.array([[1 / 3, 1 / 3]]), np.array([0.5])),
    2: (np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]]), np.full(3, 1 / 6)),
    4: (
        np.array([[_A, _A], [1 - 2 * _A, _A], [_A, 1 - 2 * _A], [_B, _B], [1 - 2 * _B, _B], [_B, 1 - 2 * _B]]),
        0.5 * np.repeat([0.223381589678011, 0.109951743655322], 3),
    ),
}


def check_element_type(element_type: str) -> None:
    if element_type not in REFERENCE_NODES:
        raise SettingsError(f"element type {element_type!r} is not supported; expected one of {ELEMENT_TYPES}")


def gauss_legendre_1d(order: int) -> tuple[ndarray, ndarray]:
    """Points (order,) and weights (order,) of the Gauss-Legendre rule on [-1, 1]."""
    if not isinstance(order, int | np.integer) or order < 1:
        raise SettingsError(f"Gauss order must be an integer >= 1, got {order!r}")
    return np.polynomial.legendre.leggauss(int(order))


def gauss_rule_quad(order: int) -> tuple[ndarray, ndarray]:
    """Tensor-product Gauss rule: points (order**2, 2), weights (order**2,), eta-major ordering."""
    x, w = gauss_legendre_1d(order)
    xi, eta = np.meshgrid(x, x, indexing="xy")
    return np.column_stack([xi.ravel(), eta.ravel()]), np.outer(w, w).ravel()


def gauss_rule(element_type: str, order: int) -> tuple[ndarray, ndarray]:
    """The integration rule of ``element_type`` at ``order`` (see the module docstring): points (n_q, 2) in
    reference coordinates and weights (n_q,), summing to the reference element's area."""
    check_element_type(element_type)
    if element_type not in TRIANGLES:
        return gauss_rule_quad(order)
    if order not in TRIANGLE_RULES:
        raise SettingsError(f"a triangle's integration order must be one of {tuple(TRIANGLE_RULES)}, got {order!r}")
    points, weights = TRIANGLE_RULES[order]
    return points.copy(), weights.copy()


def exact_rule(element_type: str) -> tuple[ndarray, ndarray]:
    """A rule exact for the Jacobian determinant of any element of this type (areas): points, weights."""
    return gauss_rule(element_type, 4 if element_type in TRIANGLES else 6)


def _triangle_functions(element_type: str, xi: ndarray, eta: ndarray) -> tuple[ndarray, ndarray]:
    """T3 / T6 shape functions from the area coordinates L = (1 - xi - eta, xi, eta): N (n, n_en), dN (n, n_en, 2)."""
    L = np.stack([1.0 - xi - eta, xi, eta], axis=-1)  # (n, 3)
    dL = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])  # dL_i / dxi_j
    if element_type == "T3":
        return L, np.broadcast_to(dL, (len(xi), 3, 2)).copy()
    pairs = np.array([[0, 1], [1, 2], [2, 0]])  # the corners of the mid-side nodes 3, 4, 5
    corner = L * (2.0 * L - 1.0)
    d_corner = (4.0 * L - 1.0)[..., None] * dL
    a, b = L[:, pairs[:, 0]], L[:, pairs[:, 1]]
    middle = 4.0 * a * b
    d_middle = 4.0 * (a[..., None] * dL[pairs[:, 1]] + b[..., None] * dL[pairs[:, 0]])
    return np.concatenate([corner, middle], axis=1), np.concatenate([d_corner, d_middle], axis=1)


def _lagrange_1d(x: ndarray) -> tuple[ndarray, ndarray]:
    """Quadratic Lagrange functions at nodes (-1, 1, 0): values and derivatives, each (n, 3)."""
    values = np.stack([0.5 * x * (x - 1.0), 0.5 * x * (x + 1.0), 1.0 - x**2], axis=-1)
    derivatives = np.stack([x - 0.5, x + 0.5, -2.0 * x], axis=-1)
    return values, derivatives


def shape_functions(element_type: str, points: ndarray) -> tuple[ndarray, ndarray]:
    """Shape functions at reference points.

    Args:
        points: (n_points, 2) reference coordinates (xi, eta).

    Returns:
        N (n_points, n_nodes_per_element) and dN (n_points, n_nodes_per_element, 2) = dN_a / dxi_j.
    """
    check_element_type(element_type)
    xi, eta = np.asarray(points, dtype=float).T
    nodes = REFERENCE_NODES[element_type]
    if element_type in TRIANGLES:
        return _triangle_functions(element_type, xi, eta)
    if element_type == "Q4":
        xa, ya = nodes[:, 0], nodes[:, 1]
        fx = 1.0 + np.outer(xi, xa)
        fy = 1.0 + np.outer(eta, ya)
        N = 0.25 * fx * fy
        dN = 0.25 * np.stack([xa * fy, ya * fx], axis=-1)
    elif element_type == "Q9":
        # Tensor product of quadratic Lagrange functions; 1D node index of each 2D node.
        ix = np.array([0, 1, 1, 0, 2, 1, 2, 0, 2])
        iy = np.array([0, 0, 1, 1, 0, 2, 1, 2, 2])
        lx, dlx = _lagrange_1d(xi)
        ly, dly = _lagrange_1d(eta)
        N = lx[:, ix] * ly[:, iy]
        dN = np.stack([dlx[:, ix] * ly[:, iy], lx[:, ix] * dly[:, iy]], axis=-1)
    else:  # Q8 serendipity
        xa, ya = nodes[:, 0], nodes[:, 1]
        X, Y = xi[:, None], eta[:, None]
        corner = (xa != 0) & (ya != 0)
        N = np.empty((len(xi), 8))
        dNx = np.empty_like(N)
        dNy = np.empty_like(N)
        c = corner
        N[:, c] = 0.25 * (1 + X * xa[c]) * (1 + Y * ya[c]) * (X * xa[c] + Y * ya[c] - 1)
        dNx[:, c] = 0.25 * xa[c] * (1 + Y * ya[c]) * (2 * X * xa[c] + Y * ya[c])
        dNy[:, c] = 0.25 * ya[c] * (1 + X * xa[c]) * (X * xa[c] + 2 * Y * ya[c])
        mx = ~corner & (xa == 0)  # mid-sides of the edges eta = +-1
        N[:, mx] = 0.5 * (1 - X**2) * (1 + Y * ya[mx])
        dNx[:, mx] = -X * (1 + Y * ya[mx])
        dNy[:, mx] = 0.5 * (1 - X**2) * ya[mx]
        my = ~corner & (ya == 0)  # mid-sides of the edges xi = +-1
        N[:, my] = 0.5 * (1 + X * xa[my]) * (1 - Y**2)
        dNx[:, my] = 0.5 * xa[my] * (1 - Y**2)
        dNy[:, my] = -Y * (1 + X * xa[my])
        dN = np.stack([dNx, dNy], axis=-1)
    return N, dN


def edge_shape_functions(n_edge_nodes: int, points: ndarray) -> tuple[ndarray, ndarray]:
    """Line shape functions at points s in [-1, 1] for 2 nodes (start, end) or 3 (start, end, middle).

    Returns N (n_points, n_edge_nodes) and dN/ds (n_points, n_edge_nodes).
    """
    s = np.asarray(points, dtype=float)
    if n_edge_nodes == 2:
        return np.stack([0.5 * (1 - s), 0.5 * (1 + s)], -1), np.stack([-0.5 + 0 * s, 0.5 + 0 * s], -1)
    if n_edge_nodes == 3:
        return _lagrange_1d(s)
    raise SettingsError(f"edges have 2 or 3 nodes, got {n_edge_nodes}")


@dataclass(frozen=True)
class ReferenceElement:
    """Shape functions of one element type at its Gauss points.

    Attributes:
        N: (n_q, n_en) shape functions at the Gauss points.
        dN: (n_q, n_en, 2) their reference derivatives.
        points: (n_q, 2) Gauss points in (xi, eta); weights: (n_q,).
    """

    element_type: str
    order: int
    points: ndarray
    weights: ndarray
    N: ndarray
    dN: ndarray

    @classmethod
    def build(cls, element_type: str, order: int) -> ReferenceElement:
        points, weights = gauss_rule(element_type, order)
        N, dN = shape_functions(element_type, points)
        return cls(element_type, order, points, weights, N, dN)
