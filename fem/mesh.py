"""Meshes: a frozen dataclass of plain arrays and structured rectangles (files: ``fem.mesh_files``).

Gauss points are numbered element-major: global Gauss point g = e * n_gauss_per_element + q, with q the
index of the element's rule (``fem.elements.gauss_rule``: eta-major for quadrilaterals).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy import ndarray

from .elements import (
    CORNERS,
    DEFAULT_GAUSS_ORDER,
    ELEMENT_EDGES,
    NODES_PER_EDGE,
    NODES_PER_ELEMENT,
    REFERENCE_NODES,
    ReferenceElement,
    check_element_type,
    shape_functions,
)
from .errors import MeshError, unknown_name

#: How far (in edge lengths) a quadratic element's mid-side node may lie from the middle third of its edge's
#: chord. The Jacobian check alone accepts a T6 mid-side node anywhere between the quarter points along the
#: edge and up to about 0.3 of its length off it (outward; 0.2 inward), which is a misplaced node, not a
#: curved edge: an arc of 60 degrees puts its mid-side node 0.13 of the chord off it.
MID_SIDE_TOLERANCE = 0.15


@dataclass(frozen=True)
class Mesh:
    """A 2D mesh of one element type.

    Attributes:
        nodes: (n_nodes, 2) reference coordinates X.
        elements: (n_elements, n_nodes_per_element) node indices, order as in ``fem.elements``.
        element_type: "Q4" | "Q8" | "Q9" | "T3" | "T6".
        node_sets: named node sets, each an int array (n_set_nodes,).
        edge_sets: named boundary edges, each (n_edges, 2) for Q4/T3 or (n_edges, 3) for Q8/Q9/T6,
            ordered (start, end, middle) with the body on the left (counter-clockwise).
        gauss_order: a quadrilateral's Gauss points per direction, a triangle's degree of exactness (1, 2, 4);
            None takes the element's default (Q4: 2, Q8: 2, Q9: 3, T3: 1, T6: 2).
    """

    nodes: ndarray
    elements: ndarray
    element_type: str = "Q8"
    node_sets: dict[str, ndarray] = field(default_factory=dict)
    edge_sets: dict[str, ndarray] = field(default_factory=dict)
    gauss_order: int | None = None

    def __post_init__(self):
        check_element_type(self.element_type)
        nodes = np.asarray(self.nodes, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != 2:
            raise MeshError(f"nodes must have shape (n_nodes, 2), got {nodes.shape}")
        elements = np.asarray(self.elements)
        n_en = NODES_PER_ELEMENT[self.element_type]
        if elements.ndim != 2 or elements.shape[1] != n_en:
            raise MeshError(f"{self.element_type} elements must have shape (n_elements, {n_en}), got {elements.shape}")
        if not np.issubdtype(elements.dtype, np.integer):
            raise MeshError(f"elements must be integer node indices, got dtype {elements.dtype}")
        if elements.size and (elements.min() < 0 or elements.max() >= len(nodes)):
            raise MeshError(
                f"element node indices must lie in [0, {len(nodes) - 1}], got [{elements.min()}, {elements.max()}]"
            )
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "elements", elements.astype(np.int64))
        node_sets = {}
        for name, members in self.node_sets.items():
            members = np.asarray(members, dtype=np.int64).ravel()
            if members.size and (members.min() < 0 or members.max() >= len(nodes)):
                raise MeshError(f"node set {name!r} holds indices outside [0, {len(nodes) - 1}]")
            node_sets[name] = members
        edge_sets = {}
        n_edge_nodes = NODES_PER_EDGE[self.element_type]
        for name, edges in self.edge_sets.items():
            edges = np.asarray(edges, dtype=np.int64).reshape(-1, n_edge_nodes) if np.size(edges) else None
            if edges is None:
                edges = np.zeros((0, n_edge_nodes), dtype=np.int64)
            edge_sets[name] = edges
        object.__setattr__(self, "node_sets", node_sets)
        object.__setattr__(self, "edge_sets", edge_sets)
        if self.gauss_order is None:
            object.__setattr__(self, "gauss_order", DEFAULT_GAUSS_ORDER[self.element_type])
        self._check_mid_side_nodes()
        self._check_jacobians()

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_elements(self) -> int:
        return len(self.elements)

    @property
    def n_nodes_per_element(self) -> int:
        return self.elements.shape[1]

    @property
    def n_gauss_per_element(self) -> int:
        return len(self.reference.weights)

    @property
    def n_gauss_points(self) -> int:
        return self.n_elements * self.n_gauss_per_element

    @cached_property
    def reference(self) -> ReferenceElement:
        """Shape functions and weights at this mesh's Gauss points."""
        return ReferenceElement.build(self.element_type, self.gauss_order)

    def node_set(self, name: str) -> ndarray:
        """The node set ``name``; a clear error listing the known sets otherwise."""
        if name not in self.node_sets:
            raise MeshError(unknown_name("node set", name, self.node_sets))
        return self.node_sets[name]

    def edge_set(self, name: str) -> ndarray:
        """The edge set ``name``; a clear error listing the known sets otherwise."""
        if name not in self.edge_sets:
            raise MeshError(unknown_name("edge set", name, self.edge_sets))
        return self.edge_sets[name]

    def find_nodes(self, predicate: Callable[[ndarray], ndarray]) -> ndarray:
        """Indices (sorted) of the nodes whose reference coordinates satisfy ``predicate``, a function of
        X (n_nodes, 2) returning a boolean array (n_nodes,)."""
        selected = np.asarray(predicate(self.nodes))
        if selected.shape != (self.n_nodes,) or selected.dtype != bool:
            raise MeshError(
                f"the predicate must return a boolean array of shape {(self.n_nodes,)}, "
                f"got {selected.dtype} {selected.shape}"
            )
        return np.flatnonzero(selected)

    def nodes_at(self, x: float | None = None, y: float | None = None, tol: float = 1e-9) -> ndarray:
        """Indices (sorted) of the nodes at X = x and/or Y = y (None: any), within tol x the mesh size.

        ``mesh.nodes_at(x=48.0, y=60.0)`` is the node at a corner; ``mesh.nodes_at(y=0.0)`` a whole side.
        """
        if x is None and y is None:
            raise MeshError("nodes_at needs x, y or both; got neither")
        slack = tol * float(np.ptp(self.nodes, axis=0).max())
        selected = np.ones(self.n_nodes, dtype=bool)
        for component, value in enumerate((x, y)):
            if value is not None:
                selected &= np.abs(self.nodes[:, component] - value) <= slack
        return np.flatnonzero(selected)

    def with_node_set(self, name: str, nodes: ndarray) -> Mesh:
        """A copy of the mesh with the node set ``name`` (node indices (n,)) added or replaced."""
        return dataclasses.replace(self, node_sets={**self.node_sets, name: np.asarray(nodes, dtype=np.int64)})

    def _check_mid_side_nodes(self) -> None:
        """Raise MeshError naming elements whose mid-side node lies off its edge: farther than
        MID_SIDE_TOLERANCE edge lengths from the middle third of the chord between the edge's corners."""
        edges = ELEMENT_EDGES[self.element_type]
        if edges.shape[1] < 3 or self.n_elements == 0:
            return
        X = self.nodes[self.elements[:, edges]]  # (e, n_edges, 3, 2): start, end, middle
        start, chord, middle = X[..., 0, :], X[..., 1, :] - X[..., 0, :], X[..., 2, :]
        length2 = np.maximum(np.einsum("eki,eki->ek", chord, chord), 1e-300)
        along = np.clip(np.einsum("eki,eki->ek", middle - start, chord) / length2, 1 / 3, 2 / 3)
        off = np.linalg.norm(middle - start - along[..., None] * chord, axis=-1) / np.sqrt(length2)
        bad = np.flatnonzero((off > MID_SIDE_TOLERANCE).any(axis=1))
        if bad.size:
            raise MeshError(
                f"{bad.size} {self.element_type} element(s) with a mid-side node off its edge (farther than "
                f"{MID_SIDE_TOLERANCE} of the edge's length from the middle third of its chord; largest "
                f"{off.max():.2f}): element ids {bad[:10].tolist()}{' ...' if bad.size > 10 else ''}"
            )

    def _check_jacobians(self) -> None:
        """Raise MeshError naming inverted or degenerate elements (det J <= 0 at a Gauss point or node)."""
        if self.n_elements == 0:
            raise MeshError("a mesh needs at least one element, got 0")
        corners = REFERENCE_NODES[self.element_type][: CORNERS[self.element_type]]
        centre = corners.mean(axis=0)
        points = np.vstack([self.reference.points, centre + 0.999 * (corners - centre)])
        _, dN = shape_functions(self.element_type, points)
        X = self.nodes[self.elements]  # (e, a, I)
        J = np.einsum("eaI,qaj->eqIj", X, dN)
        det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
        size = np.ptp(X, axis=1).max(axis=1)  # element size (e,)
        bad = np.flatnonzero((det <= 1e-12 * size[:, None] ** 2).any(axis=1))
        if bad.size:
            raise MeshError(
                f"{bad.size} inverted or degenerate element(s) (det J <= 0; nodes must be counter-clockwise):"
                " "
                f"element ids {bad[:10].tolist()}{' ...' if bad.size > 10 else ''}"
            )


def gauss_points(mesh: Mesh) -> ndarray:
    """Reference coordinates of all Gauss points, (n_gp, 2), element-major."""
    X = mesh.nodes[mesh.elements]
    return np.einsum("qa,eaI->eqI", mesh.reference.N, X).reshape(-1, 2)


# Grid offsets (di, dj) of each element's nodes in one cell of the structured grid, per element type: one
# quadrilateral a cell, or two triangles sharing the cell's diagonal from (0, 0) to its upper right.
_QUADRATIC = [(0, 0), (2, 0), (2, 2), (0, 2), (1, 0), (2, 1), (1, 2), (0, 1), (1, 1)]
_CELL_OFFSETS = {
    "Q4": [[(0, 0), (1, 0), (1, 1), (0, 1)]],
    "Q8": [_QUADRATIC[:8]],
    "Q9": [_QUADRATIC],
    "T3": [[(0, 0), (1, 0), (1, 1)], [(0, 0), (1, 1), (0, 1)]],
    "T6": [[(0, 0), (2, 0), (2, 2), (1, 0), (2, 1), (1, 1)], [(0, 0), (2, 2), (0, 2), (1, 1), (1, 2), (0, 1)]],
}


def rectangle(
    width: float,
    height: float,
    nx: int,
    ny: int,
    element: str = "Q8",
    origin: tuple[float, float] = (0.0, 0.0),
    gauss_order: int | None = None,
) -> Mesh:
    """A structured nx x ny mesh of [x0, x0 + width] x [y0, y0 + height]; triangles (T3, T6) cut each cell
    along its diagonal from the lower left, two triangles a cell.

    Node and edge sets: "left", "right", "bottom", "top" (corners belong to both adjacent sides); node
    sets of one node: "bottom-left", "bottom-right", "top-left", "top-right" (to pin a rigid-body mode).
    """
    check_element_type(element)
    for name, value in (("nx", nx), ("ny", ny)):
        if not isinstance(value, int | np.integer) or value < 1:
            raise MeshError(f"{name} must be an integer >= 1, got {value!r}")
    for name, value in (("width", width), ("height", height)):
        if not np.isfinite(value) or value <= 0:
            raise MeshError(f"{name} must be finite and > 0, got {value!r}")
    quadratic = NODES_PER_EDGE[element] == 3
    m = 2 if quadratic else 1
    gx, gy = m * nx + 1, m * ny + 1
    xs = origin[0] + np.linspace(0.0, width, gx)
    ys = origin[1] + np.linspace(0.0, height, gy)
    grid = np.arange(gx * gy).reshape(gy, gx)  # grid[j, i]
    coords = np.column_stack([np.tile(xs, gy), np.repeat(ys, gx)])
    i0 = m * np.arange(nx)[None, :].repeat(ny, 0).ravel()
    j0 = m * np.arange(ny)[:, None].repeat(nx, 1).ravel()
    elements = np.stack(
        [np.column_stack([grid[j0 + dj, i0 + di] for di, dj in offsets]) for offsets in _CELL_OFFSETS[element]],
        axis=1,
    ).reshape(-1, NODES_PER_ELEMENT[element])

    used = np.unique(elements)
    renumber = np.full(gx * gy, -1, dtype=np.int64)
    renumber[used] = np.arange(used.size)
    node_sets, edge_sets = _rectangle_sets(grid, renumber, quadratic)
    return Mesh(
        nodes=coords[used],
        elements=renumber[elements],
        element_type=element,
        node_sets=node_sets,
        edge_sets=edge_sets,
        gauss_order=gauss_order,
    )


def _rectangle_sets(grid: ndarray, renumber: ndarray, quadratic: bool) -> tuple[dict, dict]:
    """Node and edge sets of the sides and corners of a structured grid (gy, gx) of node indices,
    renumbered to the used nodes; edges counter-clockwise (start, end[, middle])."""

    def side(nodes_along: ndarray) -> tuple[ndarray, ndarray]:
        if quadratic:
            edges = np.column_stack([nodes_along[:-2:2], nodes_along[2::2], nodes_along[1:-1:2]])
        else:
            edges = np.column_stack([nodes_along[:-1], nodes_along[1:]])
        return nodes_along, edges

    sides = {
        "bottom": side(grid[0, :]),
        "right": side(grid[:, -1]),
        "top": side(grid[-1, ::-1]),
        "left": side(grid[::-1, 0]),
    }
    node_sets = {name: np.sort(renumber[nodes_along]) for name, (nodes_along, _) in sides.items()}
    corners = {
        "bottom-left": grid[0, 0],
        "bottom-right": grid[0, -1],
        "top-left": grid[-1, 0],
        "top-right": grid[-1, -1],
    }
    node_sets.update({name: renumber[[node]] for name, node in corners.items()})
    edge_sets = {name: renumber[edges] for name, (_, edges) in sides.items()}
    return node_sets, edge_sets
