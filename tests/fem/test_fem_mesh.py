"""Elements, meshes, mesh files, and clear errors on bad meshes."""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess

import meshio
import numpy as np
import pytest

from fem.assembly import Assembler
from fem.elements import REFERENCE_NODES, TRIANGLES, gauss_rule, shape_functions
from fem.errors import MeshError, SettingsError
from fem.mesh import Mesh, gauss_points, rectangle
from fem.mesh_files import read

ELEMENTS = ("Q4", "Q8", "Q9", "T3", "T6")


@pytest.mark.parametrize("element", ELEMENTS)
def test_kronecker_property_and_partition_of_unity(element):
    N, dN = shape_functions(element, REFERENCE_NODES[element])
    np.testing.assert_allclose(N, np.eye(len(N)), atol=1e-15)
    points = np.random.default_rng(1).uniform(-1, 1, (20, 2))
    N, dN = shape_functions(element, points)
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(dN.sum(axis=1), 0.0, atol=1e-14)
    # Linear completeness: sum_a N_a xi_a = xi.
    np.testing.assert_allclose(N @ REFERENCE_NODES[element], points, atol=1e-14)


CORNERS = {"bottom-left": (1.0, -1.0), "bottom-right": (3.0, -1.0), "top-left": (1.0, 0.0), "top-right": (3.0, 0.0)}


@pytest.mark.parametrize("element", ELEMENTS)
def test_rectangle_sets_area_and_gauss_points(element):
    mesh = rectangle(2.0, 1.0, 4, 3, element, origin=(1.0, -1.0))
    assert mesh.n_elements == (24 if element in TRIANGLES else 12)
    assert mesh.n_gauss_points == mesh.n_elements * mesh.n_gauss_per_element
    assert sorted(mesh.node_sets) == sorted(["bottom", "left", "right", "top", *CORNERS])
    for name, expected in CORNERS.items():
        np.testing.assert_allclose(mesh.nodes[mesh.node_sets[name]], [expected])
        assert np.intersect1d(mesh.node_sets[name], mesh.node_sets[name.split("-")[0]]).size == 1
    np.testing.assert_allclose(mesh.nodes[mesh.node_sets["left"], 0], 1.0)
    np.testing.assert_allclose(mesh.nodes[mesh.node_sets["top"], 1], 0.0)
    X = gauss_points(mesh)
    assert X.shape == (mesh.n_gauss_points, 2)
    assert X[:, 0].min() > 1.0 and X[:, 1].max() < 0.0
    # Edges are counter-clockwise: the outward normal (t_y, -t_x) of the top points up.
    top = mesh.edge_sets["top"]
    t = mesh.nodes[top[:, 1]] - mesh.nodes[top[:, 0]]
    assert np.all(-t[:, 0] > 0)


def test_gauss_order_is_configurable():
    assert rectangle(1, 1, 2, 2, "Q8").n_gauss_per_element == 4  # the paper's 2x2
    assert rectangle(1, 1, 2, 2, "Q9").n_gauss_per_element == 9
    assert rectangle(1, 1, 2, 2, "Q8", gauss_order=3).n_gauss_points == 36
    assert rectangle(1, 1, 2, 2, "T3").n_gauss_per_element == 1
    assert rectangle(1, 1, 2, 2, "T6").n_gauss_per_element == 3
    assert rectangle(1, 1, 2, 2, "T6", gauss_order=4).n_gauss_points == 8 * 6
    with pytest.raises(SettingsError, match=r"a triangle's integration order must be one of \(1, 2, 4\), got 3"):
        rectangle(1, 1, 2, 2, "T6", gauss_order=3)


@pytest.mark.parametrize("degree", [1, 2, 4])
def test_triangle_rules_integrate_their_degree_exactly(degree):
    # The integral of xi^a eta^b over the reference triangle is a! b! / (a + b + 2)!.
    points, weights = gauss_rule("T6", degree)
    for a in range(degree + 1):
        for b in range(degree + 1 - a):
            exact = math.factorial(a) * math.factorial(b) / math.factorial(a + b + 2)
            assert weights @ (points[:, 0] ** a * points[:, 1] ** b) == pytest.approx(exact, rel=1e-12)


def test_inverted_and_degenerate_elements_are_named():
    mesh = rectangle(1.0, 1.0, 3, 2, "Q4")
    elements = mesh.elements.copy()
    elements[4] = elements[4, ::-1]  # clockwise: inverted
    with pytest.raises(MeshError, match=r"element ids \[4\]"):
        Mesh(mesh.nodes, elements, "Q4")
    nodes = mesh.nodes.copy()
    nodes[mesh.elements[0, 2]] = nodes[mesh.elements[0, 0]]  # collapse element 0 (and its neighbours share it)
    with pytest.raises(MeshError, match=r"element ids \[0"):
        Mesh(nodes, mesh.elements, "Q4")


def test_wrong_shapes_are_reported():
    with pytest.raises(MeshError, match=r"shape \(n_nodes, 2\), got \(4, 3\)"):
        Mesh(np.zeros((4, 3)), np.array([[0, 1, 2, 3]]), "Q4")
    with pytest.raises(MeshError, match=r"\(n_elements, 8\), got \(1, 4\)"):
        Mesh(np.zeros((4, 2)), np.array([[0, 1, 2, 3]]), "Q8")
    with pytest.raises(MeshError, match=r"\[0, 3\], got \[0, 7\]"):
        Mesh(np.zeros((4, 2)), np.array([[0, 1, 2, 7]]), "Q4")
    with pytest.raises(MeshError, match="unknown node set 'nope'; known node sets: \\['bottom', 'bottom-left'"):
        rectangle(1, 1, 1, 1).node_set("nope")


def _write_gmsh(path, mesh: Mesh, flip_top: bool) -> None:
    top = mesh.edge_sets["top"][:, [1, 0, 2]] if flip_top else mesh.edge_sets["top"]
    left = mesh.edge_sets["left"]
    lines = np.vstack([top, left])
    tags = np.concatenate([np.full(len(top), 11), np.full(len(left), 12)])
    corner = np.array([[mesh.node_sets["bottom"][0]]])
    written = meshio.Mesh(
        np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)]),
        [("quad8", mesh.elements), ("line3", lines), ("vertex", corner)],
        cell_data={
            "gmsh:physical": [np.full(mesh.n_elements, 1), tags, np.array([13])],
            "gmsh:geometrical": [np.full(mesh.n_elements, 1), tags, np.array([13])],
        },
        field_data={"body": np.array([1, 2]), "top": np.array([11, 1]), "left": np.array([12, 1]),
                    "origin": np.array([13, 0])},
    )  # fmt: skip
    meshio.write(path, written, file_format="gmsh22", binary=False)


def test_gmsh_round_trip_with_physical_groups(tmp_path):
    mesh = rectangle(2.0, 1.0, 3, 2, "Q8")
    path = tmp_path / "block.msh"
    _write_gmsh(path, mesh, flip_top=True)  # top edges written clockwise: read() must orient them
    back = read(path)
    assert back.element_type == "Q8" and back.n_elements == mesh.n_elements
    np.testing.assert_array_equal(back.nodes, mesh.nodes)  # every node is used, order kept
    np.testing.assert_array_equal(back.elements, mesh.elements)
    for name in ("top", "left"):
        np.testing.assert_array_equal(back.node_sets[name], mesh.node_sets[name])
        np.testing.assert_array_equal(back.edge_sets[name], mesh.edge_sets[name])
    np.testing.assert_array_equal(back.node_sets["origin"], [mesh.node_sets["bottom"][0]])


def test_unsupported_cells_and_mixed_files(tmp_path):
    cubic = np.column_stack([np.random.default_rng(0).uniform(size=(10, 2)), np.zeros(10)])
    path = tmp_path / "cubic.msh"
    meshio.write(path, meshio.Mesh(cubic, [("triangle10", np.arange(10)[None])]), file_format="gmsh22", binary=False)
    with pytest.raises(MeshError, match=r"unsupported cell types \['triangle10'\]"):
        read(path)
    # A quadrilateral beside a triangle: read as triangles (tests/fem/test_fem_mixed_mesh.py), never as Q4.
    plane = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], float)
    mixed = meshio.Mesh(plane, [("triangle", np.array([[1, 4, 2]])), ("quad", np.array([[0, 1, 2, 3]]))])
    path = tmp_path / "mixed.vtu"
    meshio.write(path, mixed)
    assert read(path).n_elements == read(path, element="T3").n_elements == 3
    with pytest.raises(MeshError, match="is read as T3"):
        read(path, element="Q4")
    q8 = rectangle(1, 1, 1, 1, "Q8")
    path = tmp_path / "q8.vtu"
    meshio.write(path, meshio.Mesh(np.column_stack([q8.nodes, np.zeros(q8.n_nodes)]), [("quad8", q8.elements)]))
    with pytest.raises(MeshError, match="no quad cells"):
        read(path, element="Q4")
    assert read(path).n_elements == 1


def test_mesh_is_a_frozen_value():
    mesh = rectangle(1, 1, 2, 2, "Q4")
    with pytest.raises(dataclasses.FrozenInstanceError):
        mesh.element_type = "Q8"


FOOTING_GEO = """// half a strip footing on a layer, refined under the footing (gmsh)
Point(1) = {0, 0, 0, 0.08}; Point(2) = {0.6, 0, 0, 0.08}; Point(3) = {0.6, 0.4, 0, 0.08};
Point(4) = {0.05, 0.4, 0, 0.015}; Point(5) = {0, 0.4, 0, 0.015};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 5}; Line(5) = {5, 1};
Curve Loop(1) = {1, 2, 3, 4, 5}; Plane Surface(1) = {1};
Physical Curve("bottom") = {1}; Physical Curve("right") = {2}; Physical Curve("surface") = {3};
Physical Curve("footing") = {4}; Physical Curve("axis") = {5}; Physical Surface("soil") = {1};
Mesh.ElementOrder = 2; Mesh.SecondOrderLinear = 1;
"""


@pytest.mark.skipif(shutil.which("gmsh") is None, reason="gmsh is not installed (Debian package gmsh)")
def test_a_gmsh_t6_mesh_reads_with_its_physical_groups_as_sets(tmp_path):
    (tmp_path / "footing.geo").write_text(FOOTING_GEO)
    subprocess.run(
        ["gmsh", "-2", "-format", "msh22", "footing.geo", "-o", "footing.msh"],
        cwd=tmp_path,
        check=True,
        capture_output=True,
    )
    mesh = read(tmp_path / "footing.msh")
    assert mesh.element_type == "T6" and mesh.n_gauss_per_element == 3
    assert sorted(mesh.edge_sets) == ["axis", "bottom", "footing", "right", "surface"]
    assert all(edges.shape[1] == 3 for edges in mesh.edge_sets.values())
    np.testing.assert_allclose(mesh.nodes[mesh.node_sets["footing"], 1], 0.4)
    assert mesh.nodes[mesh.node_sets["footing"], 0].max() == pytest.approx(0.05)
    # Refined under the footing: its edges are shorter than the far side's.
    length = {
        n: np.linalg.norm(np.diff(mesh.nodes[e[:, :2]], axis=1), axis=-1).mean() for n, e in mesh.edge_sets.items()
    }
    assert length["footing"] < 0.5 * length["right"]
    assert Assembler(mesh).reference_area == pytest.approx(0.24, rel=1e-12)


def test_a_t6_mesh_round_trips_through_a_gmsh_file(tmp_path):
    mesh = rectangle(2.0, 1.0, 3, 2, "T6")
    written = meshio.Mesh(
        np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)]),
        [("triangle6", mesh.elements), ("line3", mesh.edge_sets["top"][:, [1, 0, 2]])],
        cell_data={"gmsh:physical": [np.full(mesh.n_elements, 1), np.full(3, 11)],
                   "gmsh:geometrical": [np.full(mesh.n_elements, 1), np.full(3, 11)]},
        field_data={"body": np.array([1, 2]), "top": np.array([11, 1])},
    )  # fmt: skip
    meshio.write(tmp_path / "t6.msh", written, file_format="gmsh22", binary=False)
    back = read(tmp_path / "t6.msh")
    assert back.element_type == "T6"
    np.testing.assert_array_equal(back.elements, mesh.elements)
    np.testing.assert_array_equal(back.edge_sets["top"], mesh.edge_sets["top"])  # oriented counter-clockwise again
