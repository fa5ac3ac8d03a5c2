"""XDMF/HDF5 time series for ParaView through meshio."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import SettingsError
from .mesh import Mesh

logger = logging.getLogger(__name__)

MESHIO_CELL = {"Q4": "quad", "Q8": "quad8", "Q9": "quad9"}
STRESS_MODES = ("element", "gauss")


def write_xdmf(path: str | Path, mesh: Mesh, steps: Sequence, stress: str = "element") -> Path:
    """Write one time step per item of ``steps`` (StepFields, time = load factor).

    Point data: "displacement" (n_nodes, 3) with z = 0 (ready for Warp By Vector).
    Cell data: "cauchy" and "F" as (n_elements, 4) row-major [xx, xy, yx, yy], element averages of the
    Gauss-point values (stress="element"), or all Gauss points (n_elements, 4 * n_gauss_per_element)
    with stress="gauss" (Gauss point q of element e in columns 4q..4q+3).
    """
    import meshio

    if stress not in STRESS_MODES:
        raise SettingsError(f"stress must be one of {STRESS_MODES}, got {stress!r}")
    path = Path(path)
    n_q = mesh.n_gauss_per_element
    points = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)])
    cells = [(MESHIO_CELL[mesh.element_type], mesh.elements)]

    def per_cell(values: np.ndarray) -> np.ndarray:
        values = np.asarray(values).reshape(mesh.n_elements, n_q, 4)
        return values.mean(axis=1) if stress == "element" else values.reshape(mesh.n_elements, -1)

    with meshio.xdmf.TimeSeriesWriter(path) as writer:
        writer.write_points_cells(points, cells)
        for fields in steps:
            if fields.displacement.shape != (mesh.n_nodes, 2):
                raise SettingsError(
                    f"step {fields.step}: displacement shape {fields.displacement.shape}, expected {(mesh.n_nodes, 2)}"
                )
            u = np.column_stack([fields.displacement, np.zeros(mesh.n_nodes)])
            writer.write_data(
                fields.load_factor,
                point_data={"displacement": u},
                cell_data={"cauchy": [per_cell(fields.cauchy)], "F": [per_cell(fields.F)]},
            )
    logger.info("wrote %d steps to %s", len(steps), path)
    return path
