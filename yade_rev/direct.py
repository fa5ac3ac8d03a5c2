"""Direct-DEM loading paths on one REV, in YADE alone: the references for the paper's homogeneous tests.

The REV is loaded continuously (no relaxation pauses) from its consolidated reference at the strain rate
of the quasi-static settings: ``steps_per_strain`` DEM steps per unit axial strain, records every
``axial_strain / n_records``. Axial is y, ``eps_a`` compression positive. F stays upper triangular
(velGrad[1, 0] = 0): F_yy = 1 - eps_a is imposed exactly at every record, and F_xx by the path:

- "oedometer": F_xx = 1.
- "undrained": isochoric, F_xx = 1 / F_yy step by step, so det F = 1 to round-off.
- "drained": sigma_xx held at -lateral_stress by a PI servo on velGrad[0, 0] updated every step
  (YADE-NOTES: held within 0.3 % at 1e-3 records).

``shear="stress"`` (default) holds sigma_xy at 0 by the same kind of servo on velGrad[0, 1]: the
specimens of the paper's tests have shear-free boundaries (lubricated platens, symmetry rollers), so
their mean sigma_xy is zero, while a REV sheared by F_xy = 0 builds up sigma_xy of up to ~0.1 p from its
fabric anisotropy (400 discs, undrained): a reference at F_xy = 0 is another loading path.
``shear="strain"`` keeps F_xy = 0 instead.

``relax=True`` makes the reference the twin of a homogeneous FEM x DEM run whose REVs relax after every load
step: after each record's loading the sample relaxes at velGrad = 0 as the quasi-static settings say (the
servos paused), and the record is read after it. The default loads continuously,
as the paper's direct DEM does; the two differ by what the relaxation pauses do to the sample.

Every velGrad accounts for YADE's one-step deferral (a step applies the velGrad assigned before the
previous step), so each record's F_yy equals its target to round-off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from yade_rev import live, scene
from yade_rev._finder import omega
from yade_rev.errors import SpecError
from yade_rev.rev import Rev, relax_live
from yade_rev.spec import QuasiStatic

KINDS = ("oedometer", "undrained", "drained")
SHEAR_CONTROLS = ("stress", "strain")
#: PI gains of the stress servos on (sigma_xx, sigma_xy): strain per step = (KP * err + KI * sum(err)) / k_n.
#: The shear servo tolerates a larger gain (the shear stiffness is the smaller one) and needs it: under
#: the undrained path sigma_xy builds up fastest.
SERVO_KP = np.array([0.02, 0.1])
SERVO_KI = np.array([2e-4, 2e-4])
#: Largest servo strain per step (keeps a transient from shocking the sample).
SERVO_MAX_STRAIN = 1e-4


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


def _servoed(L_strain, kind, servoed, target, integral, k_n, dt) -> np.ndarray:
    """The velocity gradient of one step: the strain path's with the PI servo of sigma_xx (drained) and
    sigma_xy (shear = "stress") on velGrad[0, 0] and [0, 1]; ``integral`` (2,) is updated in place."""
    L = L_strain.copy()
    s = scene.cauchy_stress()
    err = np.where(servoed, target - np.array([s[0, 0], s[0, 1]]), 0.0)
    integral += err
    strain = np.clip((SERVO_KP * err + SERVO_KI * integral) / k_n, -SERVO_MAX_STRAIN, SERVO_MAX_STRAIN)
    if kind == "drained":
        L[0, 0] = strain[0] / dt
    L[0, 1] = strain[1] / dt
    return L


def _record_strain_rate(kind: str, eps: float, L_prev: np.ndarray, n_new: int, dt: float) -> np.ndarray:
    """The strain path's velocity gradient (2, 2) of one record's loading, so that F_yy = 1 - eps after it.

    The record's first step still applies ``L_prev`` (YADE's one-step deferral), then ``n_new`` steps of the
    new l_yy reach the target: n - 1 of the n loading steps, or n when the record is relaxed (L_prev is then
    0, and the first relaxation step applies the last loading step's velGrad)."""
    fyy = scene.deformation_gradient()[1, 1] * (1.0 + L_prev[1, 1] * dt)
    stretch_yy = ((1.0 - eps) / fyy) ** (1.0 / n_new)
    l_yy = (stretch_yy - 1.0) / dt
    # Isochoric: each step's (1 + l_xx dt)(1 + l_yy dt) = 1 (both parts of one velGrad, deferred together).
    l_xx = (1.0 / stretch_yy - 1.0) / dt if kind == "undrained" else 0.0
    return np.array([[l_xx, 0.0], [0.0, l_yy]])


def _checked_path(rev: Rev, kind, axial_strain, n_records, lateral_stress, shear) -> float | None:
    """run_path's arguments checked (SpecError naming the bad one); returns the lateral stress it uses."""
    if kind not in KINDS:
        raise SpecError(f"kind = {kind!r}: expected one of {KINDS}")
    if shear not in SHEAR_CONTROLS:
        raise SpecError(f"shear = {shear!r}: expected one of {SHEAR_CONTROLS}")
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
    return lateral_stress


def run_path(
    rev: Rev,
    kind: str,
    axial_strain: float,
    n_records: int,
    lateral_stress: float | None = None,
    quasi_static: QuasiStatic | None = None,
    shear: str = "stress",
    relax: bool = False,
) -> PathResult:
    """Load ``rev``'s reference sample along ``kind`` to ``axial_strain`` and record ``n_records`` times
    (``relax``: relaxed before each record, the module docstring says why)."""
    lateral_stress = _checked_path(rev, kind, axial_strain, n_records, lateral_stress, shear)
    qs = quasi_static or rev.spec.quasi_static
    t0 = time.perf_counter()
    rev.restore(rev.reference)
    live.scenes().changing()  # this scene now runs the path: no REV state is live in it any more
    O = omega()
    dt = O.dt
    d_eps = axial_strain / n_records
    n = max(2, qs.n_steps(np.diag([1.0, 1.0 - d_eps])))
    Fs, sigmas, steps = [scene.deformation_gradient()], [scene.cauchy_stress()], [0]
    L_prev = np.zeros((2, 2))
    total = 0
    # Servo errors (sigma_xx, sigma_xy) and their sums; a component not servoed stays 0.
    servoed = np.array([kind == "drained", shear == "stress"])
    any_servo = bool(servoed.any())
    target = np.array([-lateral_stress if kind == "drained" else 0.0, 0.0])
    integral = np.zeros(2)
    k_n = rev.spec.k_n
    for k in range(1, n_records + 1):
        L_strain = _record_strain_rate(kind, k * d_eps, L_prev, n if relax else n - 1, dt)
        for _ in range(n):
            L = _servoed(L_strain, kind, servoed, target, integral, k_n, dt) if any_servo else L_strain.copy()
            scene.set_velgrad(L)
            O.step()
            L_prev = L
        total += n
        if relax:
            L_prev = np.zeros((2, 2))
            scene.set_velgrad(L_prev)
            O.step()  # applies the last loading velGrad (YADE's one-step deferral)
            total += 1 + relax_live(qs, O.step).steps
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


__all__ = ["KINDS", "SHEAR_CONTROLS", "PathResult", "run_path"]
