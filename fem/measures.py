"""The measures of an iterate the discretisation tests: the relative residual of free-DOF forces (total or
per direction) and the largest step along a correction that a trust region on F allows."""

from __future__ import annotations

import numpy as np
from numpy import ndarray

#: With NewtonSettings.residual_norm "per_direction", a direction's force scale is at least this fraction
#: of the total one: the test of a direction carrying little force (free lateral sides: forces at
#: round-off) stays a test of equilibrium, not of round-off, and is at most 1 / DIRECTION_SCALE_FLOOR
#: times stricter than the total's (drained biaxial tests: the lateral forces are 1/3-1/2 of the axial).
DIRECTION_SCALE_FLOOR = 0.1


def relative_residual(r: ndarray, f_int: ndarray, f_ext: ndarray, free_dofs: ndarray | None = None) -> float:
    """|r| / max(|f_int|, |f_ext|): the relative residual of every test (0 for an unloaded, unstressed body).

    r (n_free,) over the free DOFs, f_int and f_ext (n_dofs,) over all (dof = 2 node + component). With
    ``free_dofs`` (n_free,), the DOF of each entry of r, the largest of that ratio over the two directions,
    each direction's scale at least DIRECTION_SCALE_FLOOR of the total's (NewtonSettings.residual_norm)."""
    scale = max(np.linalg.norm(f_int), np.linalg.norm(f_ext))
    if not scale > 0:
        return 0.0
    if free_dofs is None:
        return float(np.linalg.norm(r) / scale)
    worst = 0.0
    for component in (0, 1):
        part = max(np.linalg.norm(f_int[component::2]), np.linalg.norm(f_ext[component::2]))
        own = np.linalg.norm(r[free_dofs % 2 == component])
        worst = max(worst, own / max(part, DIRECTION_SCALE_FLOOR * scale))
    return float(worst)


def largest_step(offset: ndarray, slope: ndarray, radius: float) -> float:
    """The largest s in [0, 1] with |offset + s slope| <= radius for every entry inside the radius
    (offset = F - F_committed, slope = dF per unit step, both (n_gp, 2, 2): F is linear in u). Entries
    already beyond it (a prescribed jump's, in the predictor) do not limit s; 0 means that an entry on
    the radius would leave it at once."""
    inside = np.abs(offset) <= radius * (1 + 1e-9)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(slope > 0, (radius - offset) / slope, np.where(slope < 0, (-radius - offset) / slope, np.inf))
    bound = bound[inside & np.isfinite(bound)]
    return float(np.clip(bound.min(), 0.0, 1.0)) if bound.size else 1.0
