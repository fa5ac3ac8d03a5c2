"""From a validated case to the objects of fem: mesh, boundary conditions, problem, stepping, Newton.

Conventions (the case format's, see cases.config):

- ``fix = "y"`` on a set: u_y = 0 (sliding; ``"xy"`` blocks both);
- ``platen = "y"``: u_y = -axial_strain * H0 * lambda (H0 the mesh's extent in y), lambda in [0, 1]
  (``loading.displacement * lambda`` when given: a footing's or a wall's displacement);
- ``pressure = r``: follower pressure r * sigma0, constant (it balances the consolidated prestress);
- ``isochoric = "x"``: u_x(lambda) on the set such that the rectangle's area stays A0 exactly,
  moving outward (away from the mesh centre), for a homogeneous field (the undrained test);
- ``periodic = "left"`` on "right": u(right) - u(left) = 0 at equal y (fem.boundary.Periodic); with
  ``isochoric = "x"`` the pair is stretched apart so that the area stays A0; with ``pressure = r`` the
  stretch is free and r * sigma0 acts on both sides (a mean lateral stress). Unlike walls, periodic
  sides let the field shear homogeneously, as an anisotropic REV needs under shear-free platens.

The reference state carries the consolidated REV's stress, Cauchy = -sigma0 I (tension positive).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from cases import bvp_sets
from cases.config import CaseConfig
from cases.errors import CaseError
from cases.sections import COMPONENTS, check_boundaries
from fem import boundary as fb
from fem import mesh as fem_mesh
from fem import mesh_files, solver
from fem.errors import FemError
from fem.second_gradient import Regularisation

logger = logging.getLogger(__name__)


def mesh_file(case: CaseConfig) -> Path | None:
    """The case's mesh file (None for the rectangle): a relative ``mesh.file`` lies next to the case file
    (a run folder's config.toml names the copy beside it), else in the working folder."""
    if case.mesh.file is None:
        return None
    path = Path(case.mesh.file)
    if not path.is_absolute() and case.source:
        candidate = Path(case.source).parent / path
        path = candidate if candidate.exists() else path
    if not path.is_file():
        raise CaseError(
            f"mesh.file = {case.mesh.file!r}: no such file (a relative path starts at the case file's folder)"
        )
    return path


def make_mesh(case: CaseConfig):
    """The case's mesh (a rectangle, or a gmsh file whose physical groups name the sets)."""
    m = case.mesh
    try:
        if m.file is None:
            return fem_mesh.rectangle(m.width, m.height, m.nx, m.ny, element=m.element)
        return mesh_files.read(mesh_file(case))
    except FemError as exc:
        raise CaseError(f"mesh: {exc}") from exc


def check_mesh_sets(case: CaseConfig, mesh) -> None:
    """Every boundary names a set of the mesh (edge sets for pressures)."""
    check_boundaries(case.boundary, mesh.node_sets.keys())
    for bc in case.boundary:
        loaded = [bc.set, bc.periodic] if bc.periodic is not None else [bc.set]
        for name in loaded if bc.pressure is not None else []:
            if name not in mesh.edge_sets:
                raise CaseError(
                    f"boundary set {name!r} carries a pressure but the mesh has no such edge set: "
                    f"expected one of {', '.join(sorted(mesh.edge_sets)) or '(none)'}"
                )
    if case.loading.kind is not None:
        bvp_sets.check_sets(case, mesh)


def conditions(case: CaseConfig, mesh) -> list:
    """The fem boundary conditions of a case."""
    sigma0 = case.sigma0
    extent = np.ptp(mesh.nodes, axis=0)
    centre = mesh.nodes.min(axis=0) + extent / 2
    platen = case.platen()

    def isochoric_stretch(component: str, sign: float):
        c, pc = COMPONENTS[component], COMPONENTS[platen.platen]
        return fb.IsochoricSide(case.loading.axial_strain, float(extent[c]), float(extent[pc]), sign)

    out: list = []
    for bc in case.boundary:
        if bc.fix is not None:
            out.extend(fb.Dirichlet(bc.set, COMPONENTS[c], 0.0) for c in bc.fix)
        elif bc.platen is not None:
            c = COMPONENTS[bc.platen]
            out.append(fb.Dirichlet(bc.set, c, case.loading.platen_displacement(float(extent[c]))))
        elif bc.periodic is not None:
            offset: list = [0.0, 0.0]
            if bc.pressure is not None:
                between = mesh.nodes[mesh.node_set(bc.set)].mean(0) - mesh.nodes[mesh.node_set(bc.periodic)].mean(0)
                offset[int(np.argmax(np.abs(between)))] = None  # the stretch normal to the sides
                out.extend(fb.Pressure(s, initial=bc.pressure * sigma0) for s in (bc.periodic, bc.set))
            if bc.isochoric is not None:
                c = COMPONENTS[bc.isochoric]
                image = mesh.nodes[mesh.node_set(bc.set), c].mean()
                sign = 1.0 if image > mesh.nodes[mesh.node_set(bc.periodic), c].mean() else -1.0
                offset[c] = isochoric_stretch(bc.isochoric, sign)
            out.append(fb.Periodic(bc.periodic, bc.set, tuple(offset)))
        elif bc.pressure is not None:
            out.append(fb.Pressure(bc.set, initial=bc.pressure * sigma0, increment=0.0))
        elif bc.isochoric is not None:
            set_centre = mesh.nodes[mesh.node_set(bc.set), COMPONENTS[bc.isochoric]].mean()
            sign = 1.0 if set_centre > centre[COMPONENTS[bc.isochoric]] else -1.0
            out.append(fb.Dirichlet(bc.set, COMPONENTS[bc.isochoric], isochoric_stretch(bc.isochoric, sign)))
    return out


def initial_stress(case: CaseConfig) -> np.ndarray:
    """The consolidated REV's stress, uniform: P = Cauchy = -sigma0 I at F = I (2, 2)."""
    return -case.sigma0 * np.eye(2)


def regularisation(case: CaseConfig, mesh) -> Regularisation:
    """The fem regularisation of a case: D = modulus * sigma0 and rho = penalty * sigma0 (the case gives them
    in units of rev.sigma0), checked against the mesh's element (the second-gradient element needs a
    quadratic one)."""
    r = case.regularisation
    try:
        out = Regularisation(r.kind, r.modulus * case.sigma0, r.penalty * case.sigma0)
        out.check(mesh)
    except FemError as exc:
        raise CaseError(f"regularisation: {exc}") from exc
    return out


def problem(case: CaseConfig, material, mesh=None):
    """The fem Problem of a case with the given material (DemMaterial, or a verification material)."""
    mesh = mesh if mesh is not None else make_mesh(case)
    check_mesh_sets(case, mesh)
    regularised = regularisation(case, mesh)
    try:
        return solver.Problem(mesh, material, conditions(case, mesh), initial_stress(case), regularisation=regularised)
    except FemError as exc:
        raise CaseError(f"boundary conditions: {exc}") from exc


def prepare(case: CaseConfig):
    """Everything that can be checked before a run folder exists: mesh, sets, conditions (the settings
    were checked when the case was loaded)."""
    mesh = make_mesh(case)
    check_mesh_sets(case, mesh)
    conds = conditions(case, mesh)
    regularisation(case, mesh)
    try:
        fb.compile_conditions(mesh, conds)
    except FemError as exc:
        raise CaseError(f"boundary conditions: {exc}") from exc
    return mesh
