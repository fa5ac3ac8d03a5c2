"""The micro measures of a REV state, one small typed record per state, and the fields made of them.

A record (:data:`MICRO_DTYPE`, a NumPy structured scalar) holds what a Gauss point's sample says of its
microstructure; arrays of records (n_gp,) travel from the workers to the material and into run.h5 as
named fields (:func:`fields`). Definitions (docs/user-guide/outputs.md):

- ``void_ratio`` e = (S - S_discs) / S_discs, S the cell's area;
- ``coordination`` z = 2 N_c / N_p over the force-carrying contacts N_c (|f| > 0) and every disc N_p,
  rattlers included (the paper states no convention; the preparation report's ``rattlers`` gives their share);
- ``fabric`` phi_ij = <n_i n_j> over the force-carrying contacts (2, 2), trace 1 (zero without contacts);
  its anisotropy a = 2 (phi_1 - phi_2) (principal values phi_1 >= phi_2; 0 isotropic, 2 all normals
  parallel) and its major direction, the angle (degrees, in (-90, 90]) of phi_1's eigenvector from x;
- ``rotation`` the mean over the discs of their rotation angle about z since the REV's reference state
  (rad, counter-clockwise positive);
- ``sliding_fraction`` the share of the contacts with f_n > 0 at the Coulomb limit,
  |f_t| >= mu f_n (1 - SLIDING_TOLERANCE) (0 without such contacts).

This module is plain NumPy (no YADE): both engines measure through :func:`measures`.
"""

from __future__ import annotations

import numpy as np

#: One state's micro measures.
MICRO_DTYPE = np.dtype(
    [
        ("void_ratio", "f8"),
        ("coordination", "f8"),
        ("fabric", "f8", (2, 2)),
        ("rotation", "f8"),
        ("sliding_fraction", "f8"),
    ]
)
#: A contact within this relative distance of the Coulomb limit is sliding (the force is capped at it).
SLIDING_TOLERANCE = 1e-6
#: The fields :func:`fields` makes: name -> (shape after the record axes, unit, what it is).
FIELDS = {
    "void_ratio": ((), "-", "void ratio e"),
    "coordination": ((), "-", "coordination number z = 2 N_c / N_p"),
    "fabric": ((2, 2), "-", "fabric tensor <n_i n_j> over contacts"),
    "fabric_anisotropy": ((), "-", "fabric anisotropy 2 (phi_1 - phi_2)"),
    "fabric_direction": ((), "deg", "angle of the fabric's major direction from x"),
    "rotation": ((), "rad", "mean disc rotation since the reference state"),
    "sliding_fraction": ((), "-", "fraction of sliding contacts"),
}


def absent(n: int) -> np.ndarray:
    """(n,) records of NaN: not measured."""
    out = np.empty(n, dtype=MICRO_DTYPE)
    for name in MICRO_DTYPE.names:
        out[name] = np.nan
    return out


def measures(
    *,
    void_ratio: float,
    n_discs: int,
    normal: np.ndarray,
    force: np.ndarray,
    normal_force: np.ndarray,
    shear_force: np.ndarray,
    mu: float,
    rotation: float,
) -> np.void:
    """The record of one state from its contacts (m of them): unit ``normal`` (m, 2), total ``force`` (m, 2),
    ``normal_force`` (m,) compressive positive, tangential force magnitude ``shear_force`` (m,); ``mu`` the
    friction coefficient; ``rotation`` the discs' mean rotation (rad)."""
    loaded = np.linalg.norm(force, axis=1) > 0
    n = normal[loaded]
    pressed = normal_force > 0
    sliding = shear_force[pressed] >= mu * normal_force[pressed] * (1.0 - SLIDING_TOLERANCE)
    out = np.empty((), dtype=MICRO_DTYPE)
    out["void_ratio"] = void_ratio
    out["coordination"] = 2.0 * np.count_nonzero(loaded) / n_discs
    out["fabric"] = np.einsum("ci,cj->ij", n, n) / len(n) if len(n) else np.zeros((2, 2))
    out["rotation"] = rotation
    out["sliding_fraction"] = float(np.mean(sliding)) if len(sliding) else 0.0
    return out[()]


def wrapped(angle: np.ndarray) -> np.ndarray:
    """Angles (rad) mapped into [-pi, pi): the difference of two orientations, not of two accumulated angles."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def fabric_anisotropy(fabric: np.ndarray) -> np.ndarray:
    """a = 2 (phi_1 - phi_2) of fabric tensors (..., 2, 2): the principal difference, (...)."""
    fabric = np.asarray(fabric, dtype=float)
    half = 0.5 * (fabric[..., 0, 0] - fabric[..., 1, 1])
    return 4.0 * np.hypot(half, 0.5 * (fabric[..., 0, 1] + fabric[..., 1, 0]))


def fabric_direction(fabric: np.ndarray) -> np.ndarray:
    """The angle (degrees, in (-90, 90]) of the major principal direction of fabric tensors (..., 2, 2), (...);
    0 for an isotropic one."""
    fabric = np.asarray(fabric, dtype=float)
    shear = 0.5 * (fabric[..., 0, 1] + fabric[..., 1, 0])
    angle = np.degrees(0.5 * np.arctan2(2.0 * shear, fabric[..., 0, 0] - fabric[..., 1, 1]))
    return np.where(angle <= -90.0, angle + 180.0, angle)


def fields(records: np.ndarray) -> dict[str, np.ndarray]:
    """The named fields (:data:`FIELDS`) of records (..., ) of MICRO_DTYPE: name -> (...) or (..., 2, 2)."""
    records = np.asarray(records)
    if records.dtype != MICRO_DTYPE:
        raise TypeError(f"records of dtype {records.dtype}, expected {MICRO_DTYPE}")
    fabric = records["fabric"]
    return {
        "void_ratio": records["void_ratio"].copy(),
        "coordination": records["coordination"].copy(),
        "fabric": fabric.copy(),
        "fabric_anisotropy": fabric_anisotropy(fabric),
        "fabric_direction": fabric_direction(fabric),
        "rotation": records["rotation"].copy(),
        "sliding_fraction": records["sliding_fraction"].copy(),
    }
