"""Compilation of boundary conditions and loads into DOF constraints (the conditions: fem.conditions,
re-exported here).

DOF numbering: dof = 2 * node + component. Dirichlet DOFs are eliminated; ties, linear constraints and
periodic pairs are enforced with Lagrange multipliers (the multipliers are the constraint forces,
reported as reactions).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy import ndarray

from .conditions import (
    Condition,
    Dirichlet,
    IsochoricSide,
    LinearConstraint,
    Periodic,
    Pressure,
    Tie,
    Traction,
)
from .errors import BoundaryError, MeshError
from .mesh import Mesh

__all__ = [
    "CompiledConditions",
    "Condition",
    "Dirichlet",
    "IsochoricSide",
    "LinearConstraint",
    "Periodic",
    "Pressure",
    "Tie",
    "Traction",
    "compile_conditions",
]

# Two Dirichlet conditions on one DOF agree when their values agree at these load factors.
PROBE_LOAD_FACTORS = (0.37, 1.0)


def _rows(columns: ndarray, coefficients: Sequence[float], n_dofs: int) -> sp.csr_matrix:
    """Constraint rows (n, n_dofs): row i is sum_j coefficients[j] * u[columns[i, j]]; columns (n, m)."""
    n, m = columns.shape
    data = np.tile(np.asarray(coefficients, dtype=float), n)
    return sp.csr_matrix((data, (np.repeat(np.arange(n), m), columns.ravel())), shape=(n, n_dofs))


@dataclass
class CompiledConditions:
    """Conditions resolved to DOFs.

    Attributes:
        fixed: (n_fixed,) Dirichlet DOFs, sorted; free: (n_free,) the others.
        C: (n_constraints, n_dofs) sparse constraint matrix of ties and linear constraints.
        pressures: (edges (n_edges, 2|3), Pressure) pairs; tractions: (edges, Traction) pairs.
    """

    n_dofs: int
    fixed: ndarray
    free: ndarray
    dirichlet: list[tuple[ndarray, Dirichlet]]
    C: sp.csr_matrix
    rhs_parts: list[Callable[[float], ndarray]] = field(default_factory=list)
    pressures: list[tuple[ndarray, Pressure]] = field(default_factory=list)
    tractions: list[tuple[ndarray, Traction]] = field(default_factory=list)

    def prescribed(self, lam: float) -> ndarray:
        """Full-length vector (n_dofs,) holding the Dirichlet values at lam (zero elsewhere)."""
        g = np.zeros(self.n_dofs)
        for dofs, condition in self.dirichlet:
            g[dofs] = condition.values(lam, len(dofs))
        return g

    def constraint_rhs(self, lam: float) -> ndarray:
        """Right-hand sides (n_constraints,) of C u = d(lam)."""
        if not self.rhs_parts:
            return np.zeros(0)
        return np.concatenate([part(lam) for part in self.rhs_parts])


@dataclass
class _Compilation:
    """The state of compile_conditions while it visits the conditions in order.

    set_by: (n_dofs,) index of the Dirichlet condition prescribing each DOF, -1 for none; probed:
    (len(PROBE_LOAD_FACTORS), n_dofs) their values at the probe load factors.
    """

    mesh: Mesh
    conditions: Sequence[Condition]
    n_dofs: int = 0
    set_by: ndarray = field(default_factory=lambda: np.zeros(0, int))
    probed: ndarray = field(default_factory=lambda: np.zeros((len(PROBE_LOAD_FACTORS), 0)))
    dirichlet: list[tuple[ndarray, Dirichlet]] = field(default_factory=list)
    rows: list[sp.csr_matrix] = field(default_factory=list)
    rhs_parts: list[Callable[[float], ndarray]] = field(default_factory=list)
    pressures: list[tuple[ndarray, Pressure]] = field(default_factory=list)
    tractions: list[tuple[ndarray, Traction]] = field(default_factory=list)
    periodic: list[Periodic] = field(default_factory=list)

    def __post_init__(self):
        self.n_dofs = 2 * self.mesh.n_nodes
        self.set_by = np.full(self.n_dofs, -1)
        self.probed = np.zeros((len(PROBE_LOAD_FACTORS), self.n_dofs))

    def nodes_of(self, name: str) -> ndarray:
        try:
            return self.mesh.node_set(name)
        except MeshError as error:
            raise BoundaryError(str(error)) from None

    def edges_of(self, name: str) -> ndarray:
        try:
            return self.mesh.edge_set(name)
        except MeshError as error:
            raise BoundaryError(str(error)) from None

    def add_rows(self, rows: sp.csr_matrix, rhs: Callable[[float], ndarray]) -> None:
        self.rows.append(rows)
        self.rhs_parts.append(rhs)


def _zeros(n: int) -> Callable[[float], ndarray]:
    """The right-hand side of n homogeneous constraint rows."""
    return lambda lam: np.zeros(n)


def _compile_dirichlet(comp: _Compilation, index: int, condition: Dirichlet) -> None:
    nodes = comp.nodes_of(condition.node_set)
    value = condition.value
    if not callable(value) and np.ndim(value) == 1 and len(value) != len(nodes):
        raise BoundaryError(f"Dirichlet({condition.node_set!r}): {len(value)} values for {len(nodes)} nodes")
    dofs = 2 * nodes + condition.component
    probe = np.stack([condition.values(lam, len(dofs)) for lam in PROBE_LOAD_FACTORS])
    taken = comp.set_by[dofs] >= 0
    clash = taken & np.any(~np.isclose(probe, comp.probed[:, dofs], rtol=1e-12, atol=1e-14), axis=0)
    if clash.any():
        dof = int(dofs[np.argmax(clash)])
        raise BoundaryError(
            f"contradictory Dirichlet conditions on node {dof // 2} component {dof % 2}: "
            f"{comp.conditions[comp.set_by[dof]]} and {condition}"
        )
    comp.set_by[dofs] = index
    comp.probed[:, dofs] = probe
    comp.dirichlet.append((dofs, condition))


def _compile_pressure(comp: _Compilation, index: int, condition: Pressure) -> None:
    comp.pressures.append((comp.edges_of(condition.edge_set), condition))


def _compile_traction(comp: _Compilation, index: int, condition: Traction) -> None:
    comp.tractions.append((comp.edges_of(condition.edge_set), condition))


def _compile_tie(comp: _Compilation, index: int, condition: Tie) -> None:
    nodes = comp.nodes_of(condition.node_set)
    if len(nodes) < 2:
        return
    dofs = 2 * nodes + condition.component
    n = len(dofs) - 1
    comp.add_rows(_rows(np.column_stack([dofs[1:], np.full(n, dofs[0])]), (1.0, -1.0), comp.n_dofs), _zeros(n))


def _compile_linear(comp: _Compilation, index: int, condition: LinearConstraint) -> None:
    nodes = np.array([t[0] for t in condition.terms])
    if np.any((nodes < 0) | (nodes >= comp.mesh.n_nodes)):
        raise BoundaryError(f"LinearConstraint nodes {nodes.tolist()} outside [0, {comp.mesh.n_nodes - 1}]")
    dofs = 2 * nodes + np.array([t[1] for t in condition.terms])
    coefficients = np.array([t[2] for t in condition.terms], dtype=float)
    row = sp.csr_matrix((coefficients, (np.zeros(len(dofs), int), dofs)), shape=(1, comp.n_dofs))
    comp.add_rows(row, lambda lam: np.array([condition.value(lam)]))


def _defer_periodic(comp: _Compilation, index: int, condition: Periodic) -> None:
    comp.periodic.append(condition)  # after every Dirichlet: which pairs need an equation depends on them


def _compile_periodic(comp: _Compilation, condition: Periodic) -> None:
    pairs = condition.pairs(comp.mesh, comp.nodes_of(condition.source), comp.nodes_of(condition.image))
    for component in (0, 1):
        dofs = 2 * pairs + component
        if condition.offset[component] is None:
            # A common unknown offset: every pair's difference equals the first pair's.
            n = len(dofs) - 1
            if n > 0:
                first = np.broadcast_to(dofs[0], (n, 2))
                columns = np.column_stack([dofs[1:, ::-1], first[:, ::-1]])
                comp.add_rows(_rows(columns, (1.0, -1.0, -1.0, 1.0), comp.n_dofs), _zeros(n))
            continue
        both_fixed = (comp.set_by[dofs[:, 0]] >= 0) & (comp.set_by[dofs[:, 1]] >= 0)
        for lam_index, lam in enumerate(PROBE_LOAD_FACTORS):
            given = comp.probed[lam_index, dofs[both_fixed, 1]] - comp.probed[lam_index, dofs[both_fixed, 0]]
            if not np.allclose(given, condition.value(component, lam), rtol=1e-12, atol=1e-14):
                raise BoundaryError(
                    f"{condition}: Dirichlet conditions on both nodes of a pair contradict its offset "
                    f"in component {component}"
                )
        tied = dofs[~both_fixed]
        n = len(tied)
        if n > 0:
            comp.add_rows(
                _rows(tied[:, ::-1], (1.0, -1.0), comp.n_dofs),
                lambda lam, n=n, k=component: np.full(n, condition.value(k, lam)),
            )


#: One builder per condition class, called in the order of the conditions.
COMPILERS: dict[type, Callable[[_Compilation, int, Any], None]] = {
    Dirichlet: _compile_dirichlet,
    Pressure: _compile_pressure,
    Traction: _compile_traction,
    Tie: _compile_tie,
    LinearConstraint: _compile_linear,
    Periodic: _defer_periodic,
}


def _compiler_of(condition) -> Callable[[_Compilation, int, Any], None]:
    for cls in type(condition).__mro__:
        if cls in COMPILERS:
            return COMPILERS[cls]
    known = ", ".join(cls.__name__ for cls in COMPILERS)
    raise BoundaryError(f"unknown condition {condition!r}; expected one of {known}")


def compile_conditions(mesh: Mesh, conditions: Sequence[Condition]) -> CompiledConditions:
    """Resolve named sets to DOFs and check for contradictions (two Dirichlet on one DOF, etc.)."""
    comp = _Compilation(mesh, conditions)
    for index, condition in enumerate(conditions):
        _compiler_of(condition)(comp, index, condition)
    for condition in comp.periodic:
        _compile_periodic(comp, condition)
    n_dofs = comp.n_dofs
    fixed = np.flatnonzero(comp.set_by >= 0)
    free = np.setdiff1d(np.arange(n_dofs), fixed)
    C = sp.vstack(comp.rows).tocsr() if comp.rows else sp.csr_matrix((0, n_dofs))
    if C.shape[0]:
        # A constraint on Dirichlet DOFs only is either redundant or contradictory: refuse both.
        only_fixed = np.flatnonzero(np.diff(C[:, free].tocsr().indptr) == 0)
        if only_fixed.size:
            raise BoundaryError(
                f"constraint rows {only_fixed[:10].tolist()} act on Dirichlet DOFs only "
                "(a Tie or LinearConstraint over nodes that are all prescribed): remove one of them"
            )
    return CompiledConditions(n_dofs, fixed, free, comp.dirichlet, C, comp.rhs_parts, comp.pressures, comp.tractions)
