"""Boundary-value problems (``[loading] kind = "footing"`` or ``"wall"``): the load-displacement curve of the
loaded set from run.h5, and its closed-form limit beside it from the friction angles of the direct DEM.

The loaded set (the platen, a rigid footing or wall) is displaced by ``loading.displacement * lambda`` in its
component. Its force is the reaction of its prescribed DOFs, sum over its nodes of f_int - f_ext (the
surcharge's share at a node it shares with the loaded surface is not the footing's); its mean pressure is the
normal component of that force over the set's length, divided by the surcharge q0 (the pressure on the set
``loading.surcharge``). A half domain's footing of width B has half of it in the mesh: force / (B / 2) is the
mean pressure all the same.

The closed forms (cases.references) are those of a weightless cohesionless layer: Prandtl's q_u = q0 N_q for
the footing, Rankine's K_p q0 for a smooth wall pushed into the soil (passive); each at the friction angle
of the direct DEM's peak of q/p' and at its critical state (the mean q/p' over the last quarter of its records).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy import ndarray

from cases import references
from cases.bvp_sets import loaded_set, surcharge
from cases.errors import CaseError
from cases.results import direct_curve

if TYPE_CHECKING:
    from coupling.runfile import RunData

logger = logging.getLogger(__name__)
#: The share of the direct path's last records whose mean q/p' is the critical state.
CRITICAL_SHARE = 0.25
#: What each kind's figure and report call the two axes, and its closed form's name.
AXES = {
    "footing": ("settlement / B", "mean footing pressure / q0", "Prandtl q0 N_q"),
    "wall": ("wall displacement / H", "mean wall pressure / q0", "Rankine K_p q0"),
}


@dataclass
class LoadCurve:
    """The loaded set's response per record (record 0: the consolidated state under the surcharge).

    Attributes:
        displacement: (n,) the set's mean displacement in the loading's direction / reference_length.
        pressure: (n,) its mean pressure (normal reaction / set length) / q0.
    """

    kind: str
    displacement: ndarray
    pressure: ndarray

    def peak(self) -> tuple[float, float]:
        """(largest pressure / q0, the displacement / reference_length there)."""
        i = int(np.nanargmax(self.pressure))
        return float(self.pressure[i]), float(self.displacement[i])


def load_curve(case, run: RunData, mesh) -> LoadCurve:
    """The load-displacement curve of a footing or wall run from its u and P fields on ``mesh`` (the case's)."""
    from fem.assembly import Assembler, pressure_force

    name, comp = loaded_set(case)
    nodes = mesh.node_set(name)
    u, P = run.u, run.P
    if u is None or P is None:
        raise CaseError("run.h5 holds no u or P fields: no load-displacement curve")
    n = min(len(u), len(P))
    loads = [(mesh.edge_set(b.set), b.pressure * case.sigma0) for b in case.boundary if b.pressure and not b.periodic]
    asm = Assembler(mesh)
    force = np.empty(n)
    for k in range(n):
        x = mesh.nodes + u[k]
        f = asm.internal_force(P[k]) - sum((pressure_force(mesh, e, x, p) for e, p in loads), np.zeros(2 * len(x)))
        force[k] = f.reshape(-1, 2)[nodes, comp].sum()
    outward = np.sign(mesh.nodes[nodes, comp].mean() - mesh.nodes[:, comp].mean())
    edges = mesh.edge_set(name)
    length = float(np.linalg.norm(mesh.nodes[edges[:, 1]] - mesh.nodes[edges[:, 0]], axis=1).sum())
    pressure = -outward * force / length / surcharge(case)
    direction = np.sign(case.loading.displacement)
    moved = direction * u[:n, nodes, comp].mean(axis=1) / case.loading.reference_length
    return LoadCurve(case.loading.kind, moved, pressure)


@dataclass(frozen=True)
class Limit:
    """The closed-form limit at one friction angle, and the measured peak over it."""

    label: str
    stress_ratio: float
    phi: float
    value: float
    ratio: float

    def line(self) -> str:
        return (
            f"{self.label}: q/p' = {self.stress_ratio:.3f}, phi = {np.degrees(self.phi):.1f} deg, "
            f"closed form {self.value:.3f} q0, measured peak / closed form = {self.ratio:.3f}"
        )


def closed_form(kind: str, phi: float) -> float:
    """The limit pressure over q0 at friction angle phi (radians): N_q (footing) or K_p (wall)."""
    if kind == "footing":
        return references.bearing_capacity_factor(phi)
    return references.passive_coefficient(phi)


def stress_ratios(direct_file: Path, sigma0: float) -> dict[str, float]:
    """The direct DEM's peak q/p' and its critical-state q/p' (the mean over the last CRITICAL_SHARE of records)."""
    curve = direct_curve(direct_file, sigma0)
    ratio = np.asarray(curve.ratio[1:], dtype=float)
    if ratio.size == 0 or not np.isfinite(ratio).any():
        raise CaseError(f"{direct_file}: no direct-DEM record to measure a friction angle from")
    tail = ratio[-max(1, round(CRITICAL_SHARE * ratio.size)) :]
    return {"peak": float(np.nanmax(ratio)), "critical state": float(np.nanmean(tail))}


def limits(kind: str, curve: LoadCurve, direct_file: Path, sigma0: float) -> list[Limit]:
    """The closed-form limit at the direct DEM's peak and critical-state angles, with the measured peak / it."""
    measured, _ = curve.peak()
    out = []
    for label, eta in stress_ratios(direct_file, sigma0).items():
        phi = references.friction_angle(eta)
        value = closed_form(kind, phi)
        out.append(Limit(label, eta, phi, value, measured / value))
    return out


def summary(curve: LoadCurve, found: list[Limit]) -> list[str]:
    """The lines the run's log and the figure print: the final and the peak load, and each closed-form ratio."""
    x_label, y_label, name = AXES[curve.kind]
    peak, at = curve.peak()
    lines = [
        f"{y_label}: final {curve.pressure[-1]:.3f} at {x_label} = {curve.displacement[-1]:.4f}, "
        f"peak {peak:.3f} at {at:.4f}"
    ]
    lines += [f"{name}, {limit.line()}" for limit in found]
    return lines
