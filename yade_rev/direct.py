"""Direct-DEM loading paths on one REV, in YADE alone: the references for the paper's homogeneous tests.

The REV is loaded continuously (no relaxation pauses) from its consolidated reference at the strain rate
of the quasi-static settings: ``steps_per_strain`` DEM steps per unit axial strain, records every
``axial_strain / n_records``. Axial is y, ``eps_a`` compression positive.

- "oedometer": F = diag(1, 1 - eps_a).
- "undrained": isochoric, F = diag(1 / (1 - eps_a), 1 - eps_a).
- "drained": F_yy = 1 - eps_a imposed; sigma_xx held at -lateral_stress and sigma_xy at 0 by a PI servo
  on velGrad[0, 0] and velGrad[0, 1] updated every step (YADE-NOTES: held within 0.3 % at 1e-3 records).
  With velGrad[1, 0] = 0, F stays upper triangular and F_yy depends on velGrad[1, 1] only.

Every segment's velGrad accounts for YADE's one-step deferral (the first step of a segment still
applies the previous segment's velGrad), so each record's F_yy equals its target to round-off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from yade_rev import scene
from yade_rev.errors import SpecError
from yade_rev.rev import Rev, velocity_gradient
from yade_rev.spec import QuasiStatic

KINDS = ("oedometer", "undrained", "drained")
#: PI gains of the drained servo: strain per step = (KP * err + KI * sum(err)) / k_n.
SERVO_KP = 0.02
SERVO_KI = 2e-4


@dataclass(frozen=True, eq=False)
class PathResult:
    """Records of a direct-DEM path (n_records + 1 rows, the first the reference).

    ``axial_strain`` (n,) measured as 1 - F_yy; ``F`` (n, 2, 2); ``cauchy`` (n, 2, 2) tension positive;
    ``dem_steps`` (n,) cumulative.
    """

    kind: str
    axial_strain: np.ndarray
    F: np.ndarray
    cauchy: np.ndarray
    dem_steps: np.ndarray
    wall_time: float
    lateral_stress: float | None = None

    @property
    def volumetric_strain(self) -> np.ndarray:
        """eps_v = (A - A0) / A0 = det F - 1 (dilation positive)."""
        return np.linalg.det(self.F) - 1.0

    @property
    def p(self) -> np.ndarray:
        """Mean stress, compression positive: -(s1 + s2) / 2."""
        return -0.5 * np.trace(self.cauchy, axis1=1, axis2=2)

    @property
    def q(self) -> np.ndarray:
        """|s1 - s2| from the principal Cauchy stresses."""
        s = self.cauchy
        return np.sqrt((s[:, 0, 0] - s[:, 1, 1]) ** 2 + 4 * s[:, 0, 1] ** 2)


def _target(kind: str, eps: float) -> np.ndarray:
    if kind == "oedometer":
        return np.diag([1.0, 1.0 - eps])
    if kind == "undrained":
        return np.diag([1.0 / (1.0 - eps), 1.0 - eps])
    raise AssertionError(kind)


def run_path(
    rev: Rev,
    kind: str,
    axial_strain: float,
    n_records: int,
    lateral_stress: float | None = None,
    quasi_static: QuasiStatic | None = None,
) -> PathResult:
    """Load ``rev``'s reference sample along ``kind`` to ``axial_strain`` and record ``n_records`` times."""
    if kind not in KINDS:
        raise SpecError(f"kind = {kind!r}: expected one of {KINDS}")
    if not (isinstance(axial_strain, int | float) and 0 < axial_strain < 1):
        raise SpecError(f"axial_strain = {axial_strain!r}: expected a number in (0, 1)")
    if isinstance(n_records, bool) or not isinstance(n_records, int) or n_records < 1:
        raise SpecError(f"n_records = {n_records!r}: expected a positive int")
    if kind == "drained":
        lateral_stress = rev.spec.sigma0 if lateral_stress is None else lateral_stress
        if not (isinstance(lateral_stress, int | float) and lateral_stress > 0):
            raise SpecError(f"lateral_stress = {lateral_stress!r}: expected a positive number (compression)")
    elif lateral_stress is not None:
        raise SpecError(f"lateral_stress = {lateral_stress!r}: expected None for kind {kind!r}")
    qs = quasi_static or rev.spec.quasi_static
    t0 = time.perf_counter()
    rev.restore(rev.reference)
    O = scene.omega()
    dt = O.dt
    d_eps = axial_strain / n_records
    n = max(2, qs.n_steps(np.diag([1.0, 1.0 - d_eps])))
    Fs, sigmas, steps = [scene.deformation_gradient()], [scene.cauchy_stress()], [0]
    L_prev = np.zeros((2, 2))
    total = 0
    integral = np.zeros(2)
    k_n = rev.spec.k_n
    for k in range(1, n_records + 1):
        eps = k * d_eps
        F_cur = scene.deformation_gradient()
        if kind == "drained":
            # The first step still applies L_prev; then n - 1 steps of the new L_yy reach the target F_yy.
            fyy = F_cur[1, 1] * (1.0 + L_prev[1, 1] * dt)
            l_yy = ((1.0 - eps) / fyy) ** (1.0 / (n - 1)) - 1.0
            l_yy /= dt
            for _ in range(n):
                s = scene.cauchy_stress()
                err = np.array([-lateral_stress - s[0, 0], -s[0, 1]])
                integral += err
                de = (SERVO_KP * err + SERVO_KI * integral) / k_n
                de = np.clip(de, -1e-4, 1e-4)
                L = np.array([[de[0] / dt, de[1] / dt], [0.0, l_yy]])
                scene.set_velgrad(L)
                O.step()
                L_prev = L
        else:
            F_first = (np.eye(2) + L_prev * dt) @ F_cur
            target = _target(kind, eps)
            L = velocity_gradient(target @ np.linalg.inv(F_first), n - 1, dt)
            scene.set_velgrad(L)
            for _ in range(n):
                O.step()
            L_prev = L
        total += n
        Fs.append(scene.deformation_gradient())
        sigmas.append(scene.cauchy_stress())
        steps.append(total)
    scene.set_velgrad(np.zeros((2, 2)))
    F = np.array(Fs)
    return PathResult(
        kind=kind,
        axial_strain=1.0 - F[:, 1, 1],
        F=F,
        cauchy=np.array(sigmas),
        dem_steps=np.array(steps),
        wall_time=time.perf_counter() - t0,
        lateral_stress=None if lateral_stress is None else float(lateral_stress),
    )


__all__ = ["KINDS", "PathResult", "run_path"]
