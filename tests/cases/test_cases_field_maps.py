"""Field maps and triangle meshes in the cases layer: a case may ask for T3/T6 rectangles, the field maps draw
one cell per Gauss point of a triangle as they do for a quadrilateral, and a map of a change is centred on 0."""

from __future__ import annotations

import numpy as np
import pytest

from cases.build import make_mesh
from cases.config import CaseError, load_case
from cases.plots import colour_limits, gauss_cells
from fem.mesh import gauss_points, rectangle


def _area(cells: np.ndarray) -> np.ndarray:
    """Shoelace areas (n,) of polygons (n, 4, 2)."""
    x, y = cells[..., 0], cells[..., 1]
    return 0.5 * (x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(axis=1)


@pytest.mark.parametrize("element", ["T3", "T6", "Q8"])
def test_field_map_cells_tile_the_mesh_one_per_gauss_point(element):
    mesh = rectangle(2.0, 1.0, 3, 2, element)
    u = 0.05 * np.random.default_rng(0).standard_normal(mesh.nodes.shape)
    cells = gauss_cells(mesh, np.zeros_like(mesh.nodes))
    assert cells.shape == (mesh.n_gauss_points, 4, 2)
    areas = _area(cells)
    assert np.all(areas > 0) and areas.sum() == pytest.approx(2.0, rel=1e-12)
    # Each cell holds its own Gauss point (the numbering matches).
    X = gauss_points(mesh)
    centres = cells.mean(axis=1)
    nearest = np.argmin(np.linalg.norm(centres[:, None] - X[None], axis=-1), axis=1)
    np.testing.assert_array_equal(nearest, np.arange(mesh.n_gauss_points))
    assert gauss_cells(mesh, u).shape == cells.shape


def test_a_case_may_mesh_its_rectangle_with_triangles():
    case = load_case("biaxial-drained-rough", overrides=["mesh.element=T6"])
    mesh = make_mesh(case)
    assert mesh.element_type == "T6" and mesh.n_gauss_per_element == 3
    with pytest.raises(CaseError, match=r"mesh\.element = 'T4': expected one of Q8, Q9, Q4, T6, T3"):
        load_case("biaxial-drained-rough", overrides=["mesh.element=T4"])


def test_the_maps_of_a_change_are_centred_on_zero():
    dilating = [np.array([0.01, 0.03]), np.array([0.02, 0.05])]
    assert colour_limits(dilating, "coolwarm") == (-0.05, 0.05)
    assert colour_limits([np.array([-0.2, 0.1])], "coolwarm") == (-0.2, 0.2)
    assert colour_limits(dilating, "viridis") == (0.01, 0.05)  # a state, not a change: its own range
