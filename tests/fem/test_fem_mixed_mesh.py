"""A gmsh mesh of quadrilaterals and triangles (gmsh's partial recombination) is read as triangles, each
quadrilateral split along its shorter diagonal: conforming (the patch test passes to round-off), the area
kept, the physical groups kept; mixed orders and a quadrilateral type asked of it are refused in one line."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from fem.assembly import Assembler
from fem.boundary import Dirichlet
from fem.errors import MeshError
from fem.materials import NeoHookean
from fem.mesh_files import read, split_quadrilaterals
from fem.solver import NewtonSettings, Problem, Stepping, solve

# A 2 x 1 block: a distorted Q8 on the left, two T6 on the right; the boundary as one physical line group.
CORNERS = np.array([[0, 0], [1.1, 0], [2, 0], [2, 1], [0.9, 1], [0, 1]], dtype=float)


def _write_mixed(path, quad: str = "quad8", triangle: str = "triangle6") -> None:
    """The block as a gmsh 2.2 file, its boundary edges in the physical group "boundary"."""
    points = list(CORNERS)

    def middle(a: int, b: int) -> int:
        points.append(0.5 * (CORNERS[a] + CORNERS[b]))
        return len(points) - 1

    edges = {(a, b): middle(a, b) for a, b in [(0, 1), (1, 4), (4, 5), (5, 0), (1, 2), (2, 3), (3, 4), (2, 4)]}
    q8 = [[0, 1, 4, 5, edges[0, 1], edges[1, 4], edges[4, 5], edges[5, 0]]]
    t6 = [[1, 2, 4, edges[1, 2], edges[2, 4], edges[1, 4]], [2, 3, 4, edges[2, 3], edges[3, 4], edges[2, 4]]]
    boundary = [[a, b, edges[a, b]] for a, b in [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0)]]
    cells = [(quad, np.array(q8) if quad == "quad8" else np.array(q8)[:, :4]),
             (triangle, np.array(t6) if triangle == "triangle6" else np.array(t6)[:, :3]),
             ("line3", np.array(boundary)) if quad == "quad8" else ("line", np.array(boundary)[:, :2])]  # fmt: skip
    mesh = meshio.Mesh(
        np.column_stack([np.array(points), np.zeros(len(points))]),
        cells,
        cell_data={
            "gmsh:physical": [np.full(len(c[1]), t) for c, t in zip(cells, (2, 2, 1), strict=True)],
            "gmsh:geometrical": [np.ones(len(c[1]), dtype=int) for c in cells],
        },
        field_data={"boundary": np.array([1, 1]), "body": np.array([2, 2])},
    )
    meshio.write(path, mesh, file_format="gmsh22", binary=False)


def test_a_mixed_mesh_is_read_as_conforming_triangles_and_passes_the_patch_test(tmp_path):
    _write_mixed(tmp_path / "mixed.msh")
    mesh = read(tmp_path / "mixed.msh")
    assert mesh.element_type == "T6" and len(mesh.elements) == 4  # the quadrilateral in two
    assert len(mesh.nodes) == 6 + 8 + 1  # its centre node added
    assert Assembler(mesh).reference_area == pytest.approx(2.0, abs=1e-14)
    boundary = mesh.node_sets["boundary"]
    assert len(boundary) == 12 and len(mesh.edge_sets["boundary"]) == 6
    F0 = np.array([[1.2, 0.1], [-0.05, 0.9]])
    target = mesh.nodes @ (F0 - np.eye(2)).T
    conditions = [Dirichlet("boundary", c, target[boundary, c]) for c in range(2)]
    tight = NewtonSettings(residual_tolerance=1e-13, criterion="residual", max_iterations=25)
    result = solve(Problem(mesh, NeoHookean(1.0, 2.0), conditions), Stepping(n_steps=2), tight)
    assert np.abs(result.fields[-1].F - F0).max() < 1e-12
    assert np.abs(result.state.displacement - target).max() < 1e-12


def test_each_quadrilateral_is_split_along_its_shorter_diagonal():
    # The diagonal 0-2 of the first is the shorter, 1-3 of the second.
    points = np.array([[0, 0], [1, 0], [1, 1], [-0.2, 1], [2, 0], [2.8, 1]], dtype=float)
    quads = np.array([[0, 1, 2, 3], [1, 4, 5, 2]])
    _, triangles = split_quadrilaterals(points, quads, "Q4")
    assert triangles.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2], [4, 5, 2]]


def test_a_linear_mixed_mesh_reads_as_t3(tmp_path):
    _write_mixed(tmp_path / "linear.msh", quad="quad", triangle="triangle")
    mesh = read(tmp_path / "linear.msh")
    assert mesh.element_type == "T3" and len(mesh.elements) == 4 and len(mesh.nodes) == 6


def test_mixed_orders_and_a_quadrilateral_asked_of_a_mixed_mesh_are_one_line(tmp_path):
    _write_mixed(tmp_path / "orders.msh", quad="quad", triangle="triangle6")
    with pytest.raises(MeshError, match="different orders"):
        read(tmp_path / "orders.msh")
    _write_mixed(tmp_path / "mixed.msh")
    with pytest.raises(MeshError, match=r"read as T6 \(its\s+quadrilaterals split\), not 'Q8'"):
        read(tmp_path / "mixed.msh", element="Q8")
