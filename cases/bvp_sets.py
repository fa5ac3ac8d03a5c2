"""The sets of a boundary-value problem (``[loading] kind``): the loaded set, on the mesh's boundary, and the
surcharge set with its pressure q0. Checked before a run folder exists (cases.build.check_mesh_sets)."""

from __future__ import annotations

import numpy as np

from cases.errors import CaseError
from cases.sections import COMPONENTS


def loaded_set(case) -> tuple[str, int]:
    """The loaded set's name and its displaced component (0: x, 1: y)."""
    platen = case.platen()
    return platen.set, COMPONENTS[platen.platen]


def boundary_edges(mesh) -> set[tuple[int, int]]:
    """The mesh's boundary edges, each as its sorted pair of corner nodes (edges of exactly one element)."""
    from fem.elements import ELEMENT_EDGES

    corners = ELEMENT_EDGES[mesh.element_type][:, :2]
    pairs = np.sort(mesh.elements[:, corners].reshape(-1, 2), axis=1)
    unique, counts = np.unique(pairs, axis=0, return_counts=True)
    return {tuple(p) for p in unique[counts == 1].tolist()}


def check_sets(case, mesh) -> None:
    """The loaded set is an edge set on the mesh's boundary; the surcharge set carries a pressure (CaseError)."""
    name, _ = loaded_set(case)
    if name not in mesh.edge_sets or not len(mesh.edge_sets[name]):
        raise CaseError(
            f"loading.kind = {case.loading.kind!r}: the loaded set {name!r} is no edge set of the mesh: expected "
            f"one of {', '.join(sorted(mesh.edge_sets)) or '(none)'}"
        )
    outside = boundary_edges(mesh)
    inner = [e for e in np.sort(mesh.edge_sets[name][:, :2], axis=1).tolist() if tuple(e) not in outside]
    if inner:
        raise CaseError(
            f"loading.kind = {case.loading.kind!r}: the loaded set {name!r} is not on the mesh's boundary "
            f"({len(inner)} of its edges lie between two elements, e.g. nodes {inner[0]})"
        )
    surcharge = case.loading.surcharge
    if not any(b.set == surcharge and b.pressure is not None and b.periodic is None for b in case.boundary):
        raise CaseError(
            f"loading.surcharge = {surcharge!r}: expected a set with a pressure ([[boundary]] set = {surcharge!r}, "
            "pressure = ...)"
        )


def surcharge(case) -> float:
    """q0: the pressure on the surcharge set (Pa, 2D: N/m)."""
    return next(b.pressure for b in case.boundary if b.set == case.loading.surcharge) * case.sigma0
