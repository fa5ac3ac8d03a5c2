"""Shared builders for the fem tests (tolerances carry their reasons beside them)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fem.boundary import Condition, Dirichlet, IsochoricSide, LinearConstraint, Tie
from fem.errors import BoundaryError
from fem.materials import NeoHookean
from fem.mesh import Mesh, rectangle
from fem.problem import Problem


def distorted_rectangle(element: str, nx: int = 3, ny: int = 3, amplitude: float = 0.2, seed: int = 0) -> Mesh:
    """A unit square whose interior nodes are moved randomly by amplitude * element size,
    with a "boundary" node set (all boundary nodes)."""
    mesh = rectangle(1.0, 1.0, nx, ny, element)
    boundary = np.unique(np.concatenate([mesh.node_sets[s] for s in ("left", "right", "bottom", "top")]))
    interior = np.setdiff1d(np.arange(mesh.n_nodes), boundary)
    rng = np.random.default_rng(seed)
    nodes = mesh.nodes.copy()
    nodes[interior] += amplitude / max(nx, ny) * (rng.random((interior.size, 2)) - 0.5)
    return dataclasses.replace(mesh, nodes=nodes, node_sets={**mesh.node_sets, "boundary": boundary})


@dataclass(frozen=True)
class IsochoricTop:
    """v(lam) = -axial_strain * height * lam (a picklable callable)."""

    axial_strain: float
    height: float

    def __call__(self, lam: float) -> float:
        return -self.axial_strain * self.height * lam


def isochoric_rectangle(
    mesh: Mesh, top: str = "top", right: str = "right", axial_strain: float = 0.1
) -> list[Condition]:
    """Undrained (isochoric) programme of a rectangle whose left and bottom sides the caller holds
    (u_x = 0 on the left, u_y = 0 at the bottom): the top is displaced down by axial_strain * H * lam,
    the right side is tied in x and moved out so that (W + u)(H + v) = W H exactly."""
    if not np.isfinite(axial_strain) or not 0.0 <= axial_strain < 1.0:
        raise BoundaryError(f"axial_strain must lie in [0, 1), got {axial_strain!r}")
    width, height = np.ptp(mesh.nodes, axis=0)
    master = int(mesh.node_set(right)[0])
    return [
        Dirichlet(top, 1, IsochoricTop(axial_strain, float(height))),
        Tie(right, 0),
        LinearConstraint(((master, 0, 1.0),), rhs=IsochoricSide(axial_strain, float(width), float(height))),
    ]


class Collapsing:
    """NeoHookean whose Gauss points ``dead`` carry no stress and no stiffness once a step is committed."""

    def __init__(self, dead: np.ndarray):
        self.elastic, self.dead, self.commits = NeoHookean(mu=1.0, lam=2.0), dead, 0

    def evaluate(self, F, tangent=True):
        P, A = self.elastic.evaluate(F, tangent)
        if self.commits:
            P[self.dead] = 0.0
            if A is not None:
                A[self.dead] = 0.0
        return P, A

    def commit(self):
        self.commits += 1

    def revert(self):
        """The collapse is the committed history's: nothing to undo within a step."""


def rough_compression(material, strain: float, n: int = 2) -> Problem:
    """A unit square of n x n Q8 compressed by ``strain`` between rough platens (both ends held in x, the top
    moved down in y)."""
    mesh = rectangle(1.0, 1.0, n, n, "Q8")
    conditions = (
        Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 0), Dirichlet("top", 1, -strain),
    )  # fmt: skip
    return Problem(mesh, material, conditions)
