"""XDMF/HDF5 time series for ParaView through meshio, from plain arrays: a mesh (:func:`write_xdmf`) or a point
cloud (:func:`write_point_xdmf`)."""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

import numpy as np

from .errors import SettingsError
from .mesh_files import MESHIO_CELL

logger = logging.getLogger(__name__)

CELL_MODES = ("element", "gauss")


def write_xdmf(
    path: str | Path,
    nodes: np.ndarray,
    elements: np.ndarray,
    element_type: str,
    times: np.ndarray,
    u: np.ndarray,
    gauss_fields: dict[str, np.ndarray] | None = None,
    *,
    mode: str = "element",
    unit_zz: tuple[str, ...] = ("F",),
) -> Path:
    """Write one time step per entry of ``times`` (e.g. the load factors).

    nodes (n_nodes, 2), elements (n_elements, n_per_element) of ``element_type`` ("Q4", "Q8", "Q9", "T3", "T6");
    u (n_t, n_nodes, 2): point data "displacement" (n_nodes, 3) with z = 0 (ready for Warp By Vector).
    gauss_fields: name -> (n_t, n_gp, 2, 2) tensors or (n_t, n_gp) scalars at the Gauss points
    (element-major, n_gp a multiple of n_elements). Tensors are written as ParaView tensors (9 values,
    row-major 3x3, the 2D tensor in the upper-left block, zz = 1 for the names in ``unit_zz``, deformation
    gradients, and 0 for the others). mode="element" writes element averages of the Gauss-point values;
    mode="gauss" one field per Gauss point q of the element instead, "<name>_<q>".
    The heavy data go to ``path`` with the suffix .h5, beside it.
    """
    import meshio

    if mode not in CELL_MODES:
        raise SettingsError(f"mode must be one of {CELL_MODES}, got {mode!r}")
    if element_type not in MESHIO_CELL:
        raise SettingsError(f"element_type {element_type!r}: expected one of {tuple(MESHIO_CELL)}")
    nodes, elements, times, u = np.asarray(nodes, float), np.asarray(elements), np.asarray(times, float), np.asarray(u)
    n_nodes, n_elements, n_t = len(nodes), len(elements), len(times)
    if u.shape != (n_t, n_nodes, 2):
        raise SettingsError(f"u has shape {u.shape}, expected {(n_t, n_nodes, 2)}")
    cell_series = [
        _cell_data(n_elements, name, values, n_t, mode, name in unit_zz)
        for name, values in (gauss_fields or {}).items()
    ]
    path = Path(path).resolve()
    points = np.column_stack([nodes, np.zeros(n_nodes)])
    # meshio 5.0 puts the .h5 file in the working directory, whatever the path: write from its folder.
    with contextlib.chdir(path.parent), meshio.xdmf.TimeSeriesWriter(path.name) as writer:
        writer.write_points_cells(points, [(MESHIO_CELL[element_type], elements)])
        for k, time in enumerate(times):
            writer.write_data(
                float(time),
                point_data={"displacement": np.column_stack([u[k], np.zeros(n_nodes)])},
                cell_data={name: [values[k]] for series in cell_series for name, values in series.items()},
            )
    logger.info("wrote %d steps to %s", n_t, path)
    return path


def write_point_xdmf(
    path: str | Path,
    points: np.ndarray,
    times: np.ndarray,
    displacement: np.ndarray,
    point_fields: dict[str, np.ndarray] | None = None,
    *,
    unit_zz: tuple[str, ...] = ("F",),
) -> Path:
    """Write a time series of a point cloud, one vertex cell a point (e.g. the Gauss points, ParaView's
    *Point Gaussian* representation), one time step per entry of ``times``.

    points (n_p, 2) reference positions; displacement (n_t, n_p, 2): point data "displacement" (z = 0), so that
    *Warp By Vector* puts each point where it is at that time; point_fields: name -> (n_t, n_p) scalars or
    (n_t, n_p, 2, 2) tensors, written as in :func:`write_xdmf` (9 values, zz = 1 for ``unit_zz``).
    The heavy data go to ``path`` with the suffix .h5, beside it.
    """
    import meshio

    points, times = np.asarray(points, float), np.asarray(times, float)
    n_p, n_t = len(points), len(times)
    displacement = np.asarray(displacement, float)
    if points.shape != (n_p, 2) or displacement.shape != (n_t, n_p, 2):
        raise SettingsError(f"points {points.shape} and displacement {displacement.shape}: expected (n_p, 2), "
                            f"({n_t}, n_p, 2)")  # fmt: skip
    data = {"displacement": np.concatenate([displacement, np.zeros((n_t, n_p, 1))], axis=2)}
    for name, values in (point_fields or {}).items():
        values = np.asarray(values, dtype=float)
        if values.shape not in ((n_t, n_p), (n_t, n_p, 2, 2)):
            raise SettingsError(f"point_fields[{name!r}] has shape {values.shape}, expected ({n_t}, {n_p})[, 2, 2]")
        data[name] = _paraview_tensor(values, name in unit_zz) if values.ndim == 4 else values
    path = Path(path).resolve()
    cells = [("vertex", np.arange(n_p).reshape(-1, 1))]
    with contextlib.chdir(path.parent), meshio.xdmf.TimeSeriesWriter(path.name) as writer:
        writer.write_points_cells(np.column_stack([points, np.zeros(n_p)]), cells)
        for k, time in enumerate(times):
            writer.write_data(float(time), point_data={name: values[k] for name, values in data.items()})
    logger.info("wrote %d steps of %d points to %s", n_t, n_p, path)
    return path


def _paraview_tensor(values: np.ndarray, unit_zz: bool) -> np.ndarray:
    """2D tensors (..., 2, 2) as ParaView's 9 values (..., 9): row-major 3x3, zz = 1 if ``unit_zz`` else 0."""
    full = np.zeros((*values.shape[:-2], 3, 3))
    full[..., :2, :2] = values
    full[..., 2, 2] = 1.0 if unit_zz else 0.0
    return full.reshape(*values.shape[:-2], 9)


def _cell_data(n_elements: int, name: str, values, n_t: int, mode: str, unit_zz: bool) -> dict[str, np.ndarray]:
    """Cell fields name -> (n_t, n_elements, 9 or 1 values) of one Gauss-point series (n_t, n_gp[, 2, 2])."""
    values = np.asarray(values, dtype=float)
    n_gp = values.shape[1] if values.ndim >= 2 else 0
    tensor = values.shape[2:] == (2, 2)
    if (
        values.ndim not in (2, 4)
        or values.shape[0] != n_t
        or n_gp == 0
        or n_gp % n_elements
        or (values.ndim == 4 and not tensor)
    ):
        raise SettingsError(
            f"gauss_fields[{name!r}] has shape {values.shape}, expected ({n_t}, n_gp) or ({n_t}, n_gp, 2, 2) "
            f"with n_gp a multiple of {n_elements} elements"
        )
    n_q = n_gp // n_elements
    if tensor:
        per_point = _paraview_tensor(values.reshape(n_t, n_elements, n_q, 2, 2), unit_zz)
    else:
        per_point = values.reshape(n_t, n_elements, n_q)
    if mode == "element":
        return {name: per_point.mean(axis=2)}
    return {f"{name}_{q}": per_point[:, :, q] for q in range(n_q)}
