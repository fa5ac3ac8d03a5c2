"""Meshes from files: any 2D mesh meshio reads (gmsh .msh included), its physical groups as named sets.

gmsh physical groups become the sets a case's boundary conditions name: a 1D group (lines) gives an edge
set and the node set of its nodes, a 0D group (points) a node set. One element type a mesh: a mesh of
quadrilaterals and triangles of one order (gmsh's partial recombination) is read as triangles, each
quadrilateral split along its shorter diagonal into two (Q8: with a centre node added at its
isoparametric centre; Q9: at its own centre node), which keeps the mesh conforming.
"""

from __future__ import annotations

import logging
from pathlib import Path

import meshio
import numpy as np
import scipy.sparse as sp
from numpy import ndarray

from .elements import ELEMENT_TYPES, NODES_PER_EDGE, check_element_type
from .errors import MeshError
from .mesh import Mesh

logger = logging.getLogger(__name__)

MESHIO_ELEMENTS = {"quad": "Q4", "quad8": "Q8", "quad9": "Q9", "triangle": "T3", "triangle6": "T6"}
MESHIO_CELL = {element: cell for cell, element in MESHIO_ELEMENTS.items()}
MESHIO_LINES = {"line": 2, "line3": 3}
IGNORED_CELLS = {"vertex"}
#: A mixed mesh's quadrilateral types and the triangle they are split into.
SPLIT_INTO = {"Q4": "T3", "Q8": "T6", "Q9": "T6"}


def _orient_edges(nodes: ndarray, elements: ndarray, edges: ndarray) -> ndarray:
    """Flip edges (n_edges, 2|3) so that the element owning each edge lies on its left."""
    if len(edges) == 0:
        return edges
    n_el, n_en = elements.shape
    incidence = sp.csr_matrix(
        (np.ones(elements.size), (np.repeat(np.arange(n_el), n_en), elements.ravel())),
        shape=(n_el, len(nodes)),
    ).T.tocsr()  # (n_nodes, n_el)
    both = incidence[edges[:, 0]].multiply(incidence[edges[:, 1]]).tocsr()
    has_owner = np.diff(both.indptr) > 0
    if not has_owner.all():
        bad = np.flatnonzero(~has_owner)[:10].tolist()
        raise MeshError(f"boundary edges {bad} do not belong to any element of the mesh")
    owner = np.asarray(both.argmax(axis=1)).ravel()
    centroid = nodes[elements[owner]].mean(axis=1)
    start, end = nodes[edges[:, 0]], nodes[edges[:, 1]]
    tangent = end - start
    outward = np.column_stack([tangent[:, 1], -tangent[:, 0]])  # right of the direction start -> end
    flip = np.einsum("ni,ni->n", outward, 0.5 * (start + end) - centroid) < 0
    oriented = edges.copy()
    oriented[flip, 0], oriented[flip, 1] = edges[flip, 1], edges[flip, 0]
    return oriented


def _physical_sets(raw, renumber: ndarray, element: str, path) -> tuple[dict[str, ndarray], dict[str, list]]:
    """gmsh physical groups of a meshio mesh: node sets (n,) and lists of edge blocks (n_edges, 2|3) by
    name, in the numbering ``renumber`` of the used nodes."""
    physical = raw.cell_data.get("gmsh:physical")
    names = {int(tag): (name, int(dim)) for name, (tag, dim) in raw.field_data.items()} if raw.field_data else {}
    node_sets: dict[str, ndarray] = {}
    edge_sets: dict[str, list] = {}
    n_edge_nodes = NODES_PER_EDGE[element]
    for index, block in enumerate(raw.cells):
        if physical is None or block.type not in (*MESHIO_LINES, "vertex"):
            continue
        tags = np.asarray(physical[index]).ravel()
        for tag in np.unique(tags):
            name = names.get(int(tag), (f"physical_{int(tag)}", 0))[0]
            members = renumber[block.data[tags == tag]]
            if np.any(members < 0):
                raise MeshError(f"{path}: physical group {name!r} uses nodes outside the {element} elements")
            if block.type == "vertex":
                node_sets[name] = np.union1d(node_sets.get(name, []), members.ravel()).astype(np.int64)
                continue
            if members.shape[1] != n_edge_nodes:
                raise MeshError(
                    f"{path}: physical group {name!r} has {block.type} edges ({members.shape[1]} nodes) "
                    f"but {element} elements need {n_edge_nodes}-node edges"
                )
            edge_sets.setdefault(name, []).append(members)
            node_sets[name] = np.union1d(node_sets.get(name, []), members.ravel()).astype(np.int64)
    return node_sets, edge_sets


def read(path: str | Path, element: str | None = None, gauss_order: int | None = None) -> Mesh:
    """Read a 2D mesh of quadrilaterals or triangles that meshio reads (gmsh .msh included).

    gmsh physical groups become named sets: 1D groups give edge sets and the node sets of their nodes,
    0D groups give node sets. Nodes not used by any element are dropped (and sets renumbered).

    Args:
        element: "Q4" | "Q8" | "Q9" | "T3" | "T6" to pick one cell block when the file holds several types.
        gauss_order: the mesh's integration order (``fem.mesh.Mesh``); None: the element's default.
    """
    try:
        raw = meshio.read(path)
    except (meshio.ReadError, UnicodeDecodeError, ValueError) as error:
        raise MeshError(f"meshio cannot read {path}: {type(error).__name__}: {error}") from error
    if raw.points.shape[1] == 3 and np.any(raw.points[:, 2] != 0.0):
        raise MeshError(f"{path}: the mesh is not plane (non-zero z coordinates); expected a 2D mesh")
    points = raw.points[:, :2]
    kinds = {block.type for block in raw.cells}
    quads = _mixed_quadrilaterals(path, kinds, element)
    if quads:
        element = SPLIT_INTO[quads]
        kinds = kinds - {MESHIO_CELL[quads]}
    element, meshio_type = _element_type(path, kinds, element)
    elements = np.vstack([b.data for b in raw.cells if b.type == meshio_type])
    if quads:
        split = [b.data for b in raw.cells if b.type == MESHIO_CELL[quads]]
        points, triangles = split_quadrilaterals(points, np.vstack(split), quads)
        logger.info("%s: %d %s quadrilaterals split into %s triangles", path, len(triangles) // 2, quads, element)
        elements = np.vstack([elements, triangles])
    used = np.unique(elements)
    renumber = np.full(len(points), -1, dtype=np.int64)
    renumber[used] = np.arange(used.size)
    nodes = points[used]
    elements = renumber[elements]

    node_sets, edge_sets = _physical_sets(raw, renumber, element, path)
    oriented = {name: _orient_edges(nodes, elements, np.vstack(parts)) for name, parts in edge_sets.items()}
    logger.info(
        "read %s: %d %s elements, %d nodes, sets %s", path, len(elements), element, len(nodes), sorted(node_sets)
    )
    return Mesh(nodes, elements, element, node_sets, oriented, gauss_order)


def _element_type(path, kinds: set[str], element: str | None) -> tuple[str, str]:
    """The element type to read from a file holding the meshio cell types ``kinds``, and its meshio name;
    MeshError for a cell type fem cannot use, or for several element types without ``element``."""
    unsupported = kinds - set(MESHIO_ELEMENTS) - set(MESHIO_LINES) - IGNORED_CELLS
    if unsupported:
        raise MeshError(
            f"{path}: unsupported cell types {sorted(unsupported)}; supported: "
            f"{sorted(MESHIO_ELEMENTS)} (elements), {sorted(MESHIO_LINES)} (boundary edges), vertex"
        )
    present = sorted({MESHIO_ELEMENTS[k] for k in kinds if k in MESHIO_ELEMENTS})
    if element is None:
        if len(present) != 1:
            raise MeshError(
                f"{path}: expected one element type, found {present or 'none'}; a mesh holds one of {ELEMENT_TYPES}"
            )
        element = present[0]
    check_element_type(element)
    meshio_type = MESHIO_CELL[element]
    if element not in present:
        raise MeshError(f"{path}: no {meshio_type} cells; the file has {sorted(kinds)}")
    return element, meshio_type


def _mixed_quadrilaterals(path, kinds: set[str], element: str | None) -> str | None:
    """The quadrilateral type of a mesh that holds triangles of the same order too (to be split), or None;
    MeshError for quadrilaterals and triangles of different orders, or a quadrilateral ``element`` asked of it."""
    present = {MESHIO_ELEMENTS[k] for k in kinds if k in MESHIO_ELEMENTS}
    quads = sorted(present & set(SPLIT_INTO))
    triangles = sorted(present - set(SPLIT_INTO))
    if not (quads and triangles):
        return None
    if len(quads) > 1 or {SPLIT_INTO[quads[0]]} != set(triangles):
        raise MeshError(f"{path}: quadrilaterals {quads} and triangles {triangles} of different orders in one mesh")
    if element is not None and element != triangles[0]:
        raise MeshError(
            f"{path}: a mesh of {quads[0]} and {triangles[0]} cells is read as {triangles[0]} (its "
            f"quadrilaterals split), not {element!r}"
        )
    return quads[0]


def split_quadrilaterals(points: ndarray, quads: ndarray, quad_type: str) -> tuple[ndarray, ndarray]:
    """Each quadrilateral (n, 4|8|9) of ``quad_type`` split along its shorter diagonal into two triangles
    (T3 or T6, corners counter-clockwise as the quadrilateral's); returns the points (n_points + added, 2),
    with a centre node added per Q8, and the triangles (2 n, 3|6), the two of quadrilateral i at 2 i, 2 i + 1."""
    corner = points[quads[:, :4]]
    along_02 = np.linalg.norm(corner[:, 2] - corner[:, 0], axis=1) <= np.linalg.norm(
        corner[:, 3] - corner[:, 1], axis=1
    )
    if quad_type == "Q4":
        first = np.where(along_02[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
        second = np.where(along_02[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
        return points, np.stack([first, second], axis=1).reshape(-1, 3)
    if quad_type == "Q8":  # the serendipity map at (0, 0): -1/4 of the corners + 1/2 of the mid-sides
        centres = -0.25 * corner.sum(axis=1) + 0.5 * points[quads[:, 4:8]].sum(axis=1)
        centre = len(points) + np.arange(len(quads))
        points = np.vstack([points, centres])
    else:
        centre = quads[:, 8]
    full = np.column_stack([quads[:, :8], centre])  # corners 0-3, mid-sides 4-7 (0-1, 1-2, 2-3, 3-0), centre 8
    first = np.where(along_02[:, None], full[:, [0, 1, 2, 4, 5, 8]], full[:, [0, 1, 3, 4, 8, 7]])
    second = np.where(along_02[:, None], full[:, [0, 2, 3, 8, 6, 7]], full[:, [1, 2, 3, 5, 6, 8]])
    return points, np.stack([first, second], axis=1).reshape(-1, 6)
