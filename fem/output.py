"""XDMF/HDF5 time series for ParaView through meshio."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import SettingsError
from .mesh import Mesh

logger = logging.getLogger(__name__)

MESHIO_CELL = {"Q4": "quad", "Q8": "quad8", "Q9": "quad9"}
STRESS_MODES = ("element", "gauss")


def write_xdmf(
    path: str | Path,
    mesh: Mesh,
    steps: Sequence,
    stress: str = "element",
    gauss_scalars: dict[str, np.ndarray] | None = None,
) -> Path:
    """Write one time step per item of ``steps`` (StepFields, time = load factor).

    Point data: "displacement" (n_nodes, 3) with z = 0 (ready for Warp By Vector).
    Cell data: "cauchy" and "F" as ParaView tensors (n_elements, 9), row-major 3x3 with the 2D tensor in
    the upper-left block (zz = 1 for F, 0 for cauchy), element averages of the Gauss-point values
    (stress="element"); with stress="gauss" one pair per Gauss point q instead: "cauchy_q", "F_q".
    gauss_scalars: more Gauss-point fields, name -> (n_steps, n_gp), written like the tensors.
    The heavy data go to ``path`` with the suffix .h5, beside it.
    """
    import meshio

    if stress not in STRESS_MODES:
        raise SettingsError(f"stress must be one of {STRESS_MODES}, got {stress!r}")
    path = Path(path)
    n_q = mesh.n_gauss_per_element
    points = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)])
    cells = [(MESHIO_CELL[mesh.element_type], mesh.elements)]

    def tensors(name: str, values: np.ndarray, zz: float) -> dict[str, list[np.ndarray]]:
        full = np.zeros((mesh.n_elements, n_q, 3, 3))
        full[:, :, :2, :2] = np.asarray(values).reshape(mesh.n_elements, n_q, 2, 2)
        full[:, :, 2, 2] = zz
        if stress == "element":
            return {name: [full.mean(axis=1).reshape(-1, 9)]}
        return {f"{name}_{q}": [full[:, q].reshape(-1, 9)] for q in range(n_q)}

    def scalars(name: str, values: np.ndarray) -> dict[str, list[np.ndarray]]:
        per_point = np.asarray(values, dtype=float).reshape(mesh.n_elements, n_q)
        if stress == "element":
            return {name: [per_point.mean(axis=1)]}
        return {f"{name}_{q}": [per_point[:, q]] for q in range(n_q)}

    gauss_scalars = gauss_scalars or {}
    for name, values in gauss_scalars.items():
        if np.shape(values) != (len(steps), mesh.n_gauss_points):
            raise SettingsError(
                f"gauss_scalars[{name!r}] has shape {np.shape(values)}, expected {(len(steps), mesh.n_gauss_points)}"
            )
    path = path.resolve()
    # meshio 5.0 puts the .h5 file in the working directory, whatever the path: write from its folder.
    with contextlib.chdir(path.parent), meshio.xdmf.TimeSeriesWriter(path.name) as writer:
        writer.write_points_cells(points, cells)
        for k, fields in enumerate(steps):
            if fields.displacement.shape != (mesh.n_nodes, 2):
                raise SettingsError(
                    f"step {fields.step}: displacement shape {fields.displacement.shape}, expected {(mesh.n_nodes, 2)}"
                )
            u = np.column_stack([fields.displacement, np.zeros(mesh.n_nodes)])
            writer.write_data(
                fields.load_factor,
                point_data={"displacement": u},
                cell_data={
                    **tensors("cauchy", fields.cauchy, 0.0),
                    **tensors("F", fields.F, 1.0),
                    **{k_: v for name, values in gauss_scalars.items() for k_, v in scalars(name, values[k]).items()},
                },
            )
    logger.info("wrote %d steps to %s", len(steps), path)
    return path
