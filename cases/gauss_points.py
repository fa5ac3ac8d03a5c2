"""The Gauss-point time series for ParaView, ``gauss.xdmf`` beside ``fields.xdmf``: every Gauss-point field at
its own point, not averaged over the element.

``fields.xdmf`` is the mesh (nodal displacement, element averages); ``gauss.xdmf`` is a cloud of points, one
vertex cell per Gauss point at its reference position, with the point data "displacement" that moves it to
where the deformed mesh carries it (ParaView: *Warp By Vector*, then the *Point Gaussian* representation) and
each field's value at that point: the stresses, F, the shear strain and the micro measures of its REV.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from cases.errors import CaseError
from fem.elements import TRIANGLE_RULES, TRIANGLES, ReferenceElement
from fem.output import write_point_xdmf
from yade_rev import micro

logger = logging.getLogger(__name__)

GAUSS_FILE = "gauss.xdmf"


def reference_element(element_type: str, n_q: int) -> ReferenceElement:
    """The element of ``element_type`` whose rule has ``n_q`` points (the rule a run file's fields were made
    with: its Gauss points per element), or CaseError when no rule has that many."""
    orders = TRIANGLE_RULES if element_type in TRIANGLES else range(1, 7)
    for order in orders:
        element = ReferenceElement.build(element_type, order)
        if len(element.points) == n_q:
            return element
    raise CaseError(f"{n_q} Gauss points per {element_type} element: no integration rule of fem has that many")


def gauss_positions(nodes: np.ndarray, elements: np.ndarray, element_type: str, u: np.ndarray, n_gp: int):
    """Reference positions (n_gp, 2) of the Gauss points (element-major, as fem numbers them) and their
    displacements (n_t, n_gp, 2) interpolated from the nodal displacements u (n_t, n_nodes, 2)."""
    elements = np.asarray(elements)
    n_q, rest = divmod(n_gp, len(elements))
    if rest:
        raise CaseError(f"{n_gp} Gauss points on {len(elements)} elements: not a whole number per element")
    N = reference_element(element_type, n_q).N  # (n_q, n_en)
    X = np.einsum("qa,eaI->eqI", N, np.asarray(nodes, float)[elements]).reshape(-1, 2)
    displacement = np.einsum("qa,teaI->teqI", N, np.asarray(u, float)[:, elements]).reshape(len(u), -1, 2)
    return X, displacement


def element_fields(fields: dict[str, np.ndarray], n_elements: int) -> dict[str, np.ndarray]:
    """``fields`` (name -> (n_t, n_gp[, 2, 2])) for fields.xdmf's element averages: the fabric's anisotropy and
    direction become those of each element's mean fabric, repeated at its Gauss points (so that their average
    is that), since a mean of angles or of principal differences is not the mean tensor's."""
    if "fabric" not in fields:
        return fields
    fabric = np.asarray(fields["fabric"])
    n_t, n_gp = fabric.shape[:2]
    mean = fabric.reshape(n_t, n_elements, n_gp // n_elements, 2, 2).mean(axis=2, keepdims=True)
    repeated = np.broadcast_to(mean, (n_t, n_elements, n_gp // n_elements, 2, 2)).reshape(n_t, n_gp, 2, 2)
    return fields | {
        "fabric_anisotropy": micro.fabric_anisotropy(repeated),
        "fabric_direction": micro.fabric_direction(repeated),
    }


def write_gauss_xdmf(path: Path, run, fields: dict[str, np.ndarray]) -> Path:
    """``gauss.xdmf`` (and its .h5) of ``run`` (a coupling.runfile.RunData): ``fields`` name -> (n_records, n_gp)
    or (n_records, n_gp, 2, 2) at the Gauss points, one time step per record at its load factor."""
    n_gp = next(iter(fields.values())).shape[1]
    X, displacement = gauss_positions(run.nodes, run.elements, run.element_type, run.u, n_gp)
    path = write_point_xdmf(path, X, run.column("load_factor"), displacement, fields)
    logger.info("wrote %s (and %s) for ParaView: %d Gauss points", path, path.with_suffix(".h5").name, n_gp)
    return path
