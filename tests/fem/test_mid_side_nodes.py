"""A quadratic element's mid-side node off its edge is refused when the mesh is made (fem.mesh.Mesh), also
where the Jacobian check alone lets it through; curved edges and the shipped meshes pass."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fem import mesh_files
from fem.elements import REFERENCE_NODES, gauss_rule, shape_functions
from fem.errors import MeshError
from fem.mesh import MID_SIDE_TOLERANCE, Mesh, rectangle

ROOT = Path(__file__).resolve().parents[2]
T6 = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5]], float)
ONE = np.array([[0, 1, 2, 3, 4, 5]])


def _moved(middle) -> np.ndarray:
    nodes = T6.copy()
    nodes[3] = middle
    return nodes


@pytest.mark.parametrize("middle", [(0.5, -0.25), (0.5, 0.18), (0.3, -0.2)])
def test_a_mid_side_node_off_its_edge_is_refused(middle):
    with pytest.raises(MeshError, match=r"mid-side node off its edge .* element ids \[0\]"):
        Mesh(_moved(middle), ONE, "T6")


def test_the_jacobian_check_alone_accepts_those_nodes():
    """Why the check exists: a node a quarter of the edge off its edge still makes an element whose Jacobian is
    positive at its Gauss points and near its corners (where the Jacobian check looks)."""
    nodes = _moved((0.5, -0.25))
    corners = REFERENCE_NODES["T6"][:3]
    centre = corners.mean(axis=0)
    points = np.vstack([gauss_rule("T6", 2)[0], centre + 0.999 * (corners - centre)])
    _, dN = shape_functions("T6", points)
    J = np.einsum("aI,qaj->qIj", nodes, dN)
    assert np.all(np.linalg.det(J) > 0)


def test_curved_edges_and_the_shipped_meshes_pass():
    angle = np.radians(60)  # an edge on an arc of 60 degrees: its mid-side node on the arc
    sagitta = (1 - np.cos(angle / 2)) / (2 * np.sin(angle / 2))
    assert sagitta < MID_SIDE_TOLERANCE
    Mesh(_moved((0.5, -sagitta)), ONE, "T6")
    for element in ("Q8", "Q9", "T6"):
        rectangle(1.0, 2.0, 3, 2, element=element)
    shipped = [*sorted((ROOT / "cases" / "meshes").glob("*.msh")), ROOT / "docs/user-guide/examples/block.msh"]
    for path in shipped:
        mesh_files.read(path)
