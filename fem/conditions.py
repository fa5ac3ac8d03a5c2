"""Boundary conditions and loads (values grow with the load factor lam in [0, 1] unless said).

DOF numbering: dof = 2 * node + component. ``fem.boundary`` compiles them to DOFs and re-exports them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy import ndarray

from .errors import BoundaryError
from .mesh import Mesh

Value = float | Callable[[float], float] | ndarray


def _check_component(component: int, where: str) -> None:
    if component not in (0, 1):
        raise BoundaryError(f"{where}: component must be 0 (x) or 1 (y), got {component!r}")


@dataclass(frozen=True)
class Dirichlet:
    """Prescribed displacement component on a node set.

    u_component = value * lam for a float; value(lam) for a callable (nonlinear programmes); for an
    array (n_set_nodes,) in the order of the node set, value[n] * lam on each node.
    """

    node_set: str
    component: int
    value: Value = 0.0

    def __post_init__(self):
        _check_component(self.component, f"Dirichlet({self.node_set!r})")
        if not callable(self.value) and not np.all(np.isfinite(np.asarray(self.value, dtype=float))):
            raise BoundaryError(f"Dirichlet({self.node_set!r}): value must be finite, got {self.value!r}")

    def values(self, lam: float, n_nodes: int) -> ndarray:
        """Prescribed values (n_nodes,) at load factor lam."""
        if callable(self.value):
            return np.full(n_nodes, float(self.value(lam)))
        value = np.asarray(self.value, dtype=float)
        return np.broadcast_to(value * lam, (n_nodes,)).copy()


@dataclass(frozen=True)
class Pressure:
    """Follower pressure p(lam) = initial + lam * increment on an edge set, positive = compressive
    (pushes into the body); acts on the current boundary, its load stiffness enters the tangent."""

    edge_set: str
    initial: float = 0.0
    increment: float = 0.0

    def __post_init__(self):
        if not (np.isfinite(self.initial) and np.isfinite(self.increment)):
            raise BoundaryError(f"Pressure({self.edge_set!r}): initial and increment must be finite")

    def value(self, lam: float) -> float:
        return self.initial + lam * self.increment


@dataclass(frozen=True)
class Traction:
    """Edge traction t(lam) on an edge set, in any direction: ``t`` is a (2,) vector scaled by lam or a
    callable t(lam) -> (2,).

    Dead (``follower=False``): t is a force per unit reference length of fixed direction. Follower: t is
    given in the reference configuration and rotates and stretches with the edge (a force per unit
    current length at a fixed angle to the edge; t = -p n is Pressure(p)); its load stiffness enters the
    tangent.
    """

    edge_set: str
    t: Sequence[float] | Callable[[float], Sequence[float]]
    follower: bool = False

    def __post_init__(self):
        if not callable(self.t):
            t = np.asarray(self.t, dtype=float)
            if t.shape != (2,) or not np.all(np.isfinite(t)):
                raise BoundaryError(
                    f"Traction({self.edge_set!r}): t must be a finite (2,) vector or a callable, got {self.t!r}"
                )
            object.__setattr__(self, "t", t)

    def value(self, lam: float) -> ndarray:
        """The traction (2,) at load factor lam."""
        if not callable(self.t):
            return self.t * lam
        t = np.asarray(self.t(lam), dtype=float)
        if t.shape != (2,) or not np.all(np.isfinite(t)):
            raise BoundaryError(f"Traction({self.edge_set!r}): t(lam={lam}) must be a finite (2,) vector, got {t!r}")
        return t


@dataclass(frozen=True)
class Tie:
    """All nodes of the set share one displacement in ``component`` (rigid platen)."""

    node_set: str
    component: int

    def __post_init__(self):
        _check_component(self.component, f"Tie({self.node_set!r})")


@dataclass(frozen=True)
class LinearConstraint:
    """sum_terms coefficient * u[node, component] = rhs (a float scaled by lam, or rhs(lam))."""

    terms: tuple[tuple[int, int, float], ...]
    rhs: float | Callable[[float], float] = 0.0

    def __post_init__(self):
        if len(self.terms) == 0:
            raise BoundaryError("LinearConstraint needs at least one (node, component, coefficient) term")
        for term in self.terms:
            if len(term) != 3:
                raise BoundaryError(f"LinearConstraint term must be (node, component, coefficient), got {term}")
            _check_component(term[1], "LinearConstraint")

    def value(self, lam: float) -> float:
        return float(self.rhs(lam)) if callable(self.rhs) else float(self.rhs) * lam


@dataclass(frozen=True)
class Periodic:
    """The nodes of ``image`` follow their partners on ``source``: u(image) - u(source) = offset(lam).

    The sides of a periodic cell: partners are matched by one translation X_image = X_source + d
    (d from the sets' centres), so both sets must be congruent. ``offset`` = (x, y), each a float
    scaled by lam, a callable of lam (an isochoric stretch, say), or None: an unknown offset common
    to every pair, the cell's stretch, which pressures on both sides then load (its work-conjugate
    is their resultant: a mean lateral stress, whatever the tilt of the sides). Unlike two walls, a periodic
    pair lets a homogeneous field shear (u_x = gamma y on both sides), which an anisotropic material
    needs in order to deform homogeneously under shear-free boundaries. A pair whose DOFs of one
    component are both Dirichlet gets no equation there; their prescribed values must then agree
    with the offset.
    """

    source: str
    image: str
    offset: tuple[float | Callable[[float], float] | None, float | Callable[[float], float] | None] = (0.0, 0.0)

    def __post_init__(self):
        if self.source == self.image:
            raise BoundaryError(f"Periodic: source and image are both {self.source!r}; expected two sets")
        if len(self.offset) != 2:
            raise BoundaryError(f"Periodic({self.source!r}, {self.image!r}): offset must be (x, y), got {self.offset}")
        for value in self.offset:
            if value is not None and not callable(value) and not np.isfinite(float(value)):
                raise BoundaryError(f"Periodic({self.source!r}, {self.image!r}): offset must be finite, got {value}")

    def value(self, component: int, lam: float) -> float:
        """The prescribed offset of ``component`` at lam (not for a None, unknown, offset)."""
        offset = self.offset[component]
        return float(offset(lam)) if callable(offset) else float(offset) * lam

    def pairs(self, mesh: Mesh, source: ndarray, image: ndarray) -> ndarray:
        """(n_pairs, 2) node pairs (source node, its image), or BoundaryError if the sets are not congruent."""
        if len(source) != len(image):
            raise BoundaryError(
                f"Periodic: set {self.source!r} has {len(source)} nodes and {self.image!r} {len(image)}; "
                "expected congruent sides"
            )
        translation = mesh.nodes[image].mean(axis=0) - mesh.nodes[source].mean(axis=0)
        target = mesh.nodes[source] + translation
        distance = np.linalg.norm(target[:, None, :] - mesh.nodes[image][None, :, :], axis=2)
        partner = distance.argmin(axis=1)
        size = float(np.ptp(mesh.nodes, axis=0).max())
        if np.any(distance[np.arange(len(source)), partner] > 1e-9 * size) or len(set(partner)) != len(source):
            raise BoundaryError(
                f"Periodic: the nodes of {self.image!r} are not those of {self.source!r} translated by "
                f"{translation.tolist()}; expected congruent sides"
            )
        return np.column_stack([source, image[partner]])


Condition = Dirichlet | Pressure | Traction | Tie | LinearConstraint | Periodic


@dataclass(frozen=True)
class IsochoricSide:
    """u(lam) of a side such that (W + |u|)(H + v(lam)) = W H exactly; ``outward`` = +1 for a side at
    the larger coordinate (it moves in +x), -1 for one at the smaller."""

    axial_strain: float
    width: float
    height: float
    outward: float = 1.0

    def __call__(self, lam: float) -> float:
        current_height = self.height * (1.0 - self.axial_strain * lam)
        return self.outward * (self.width * self.height / current_height - self.width)
