"""Preparation of the dense, isotropically consolidated sample (DESIGN.md "The micro model").

1. A random loose cloud (packing fraction 0.4, no overlaps) in a square periodic cell.
2. Frictionless compaction by a full-tensor stress servo on ``Cell.velGrad`` (the symmetric strain
   rate is proportional to ``target - sigma``, all three in-plane components, so the shear stress is
   driven to zero too, which PeriTriaxController's diagonal servo does not do), Newton damping 0.2.
3. Friction switched on (materials and existing contacts), the servo continues until every
   component of ``sigma + sigma0 I`` is below ``pressure_tolerance * sigma0`` and the unbalanced-force
   ratio below 1e-4.
4. velGrad = 0 (one more step completes the deferred assignment), damping back to the spec's,
   ``trsf = I`` (F is measured from here), a short relaxation.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from yade_rev import scene
from yade_rev._finder import omega
from yade_rev.errors import RelaxationError
from yade_rev.spec import RevSpec

log = logging.getLogger(__name__)

COMPACTION_DAMPING = 0.2
#: Largest strain per step of the servo (as YADE-NOTES' PeriTriaxController maxStrainRate * dt).
MAX_STRAIN_PER_STEP = 1e-4
FINAL_UNBALANCED = 1e-4


def servo(
    spec: RevSpec,
    target: np.ndarray,
    *,
    tolerance: float,
    unbalanced_tolerance: float,
    max_steps: int,
    gain: float = 0.02,
    every: int = 5,
) -> tuple[int, float]:
    """Drive the live scene's 2D stress to ``target`` through velGrad; return (steps, unbalanced).

    The strain per step is ``gain * (target - sigma) / k_n`` (the packing's modulus is of order k_n),
    clipped to MAX_STRAIN_PER_STEP; symmetric (no spin).
    """
    O = omega()
    dt = O.dt
    steps = 0
    unb = np.inf
    scale = spec.sigma0
    while steps < max_steps:
        sigma = scene.cauchy_stress()
        err = target - sigma
        rel = float(np.max(np.abs(err))) / scale
        if rel < 3 * tolerance and steps % (10 * every) == 0:
            unb = scene.unbalanced()
            if rel < tolerance and unb < unbalanced_tolerance:
                break
        de = np.clip(gain * err / spec.k_n, -MAX_STRAIN_PER_STEP, MAX_STRAIN_PER_STEP)
        scene.set_velgrad(0.5 * (de + de.T) / dt)
        for _ in range(every):
            O.step()
        steps += every
    else:
        raise RelaxationError(
            f"consolidation to {target.tolist()} did not converge in {max_steps} steps: stress "
            f"{scene.cauchy_stress().tolist()}, unbalanced {unb:.2e} (expected stress within "
            f"{tolerance} sigma0 and unbalanced < {unbalanced_tolerance})"
        )
    scene.set_velgrad(np.zeros((2, 2)))
    O.step()
    return steps + 1, unb


def prepare(spec: RevSpec, *, max_steps: int = 400_000) -> dict:
    """Build and consolidate ``spec``'s sample in the live scene; return the report fields."""
    t0 = time.perf_counter()
    scene.build_scene(spec, friction=0.0, damping=COMPACTION_DAMPING)
    O = omega()
    target = -spec.sigma0 * np.eye(2)
    tol = spec.pressure_tolerance
    n1, _ = scene_servo_stage(spec, target, tol, 1e-2, max_steps)
    scene.set_friction(spec.mu)
    n2, _ = scene_servo_stage(spec, target, tol, FINAL_UNBALANCED, max_steps)
    newton = next(e for e in O.engines if type(e).__name__ == "NewtonIntegrator")
    newton.damping = spec.numerical_damping
    if "cohesion" in spec.effects:
        ip2 = O.engines[2].physDispatcher.functors[0]
        ip2.setCohesionNow = True
        O.step()
    O.cell.trsf = scene.to_matrix3(np.eye(2))
    n3 = 0
    for _ in range(100):
        O.step()
        n3 += 1
    log.info("prepared %d discs in %d + %d + %d steps, %.1f s", spec.n_discs, n1, n2, n3, time.perf_counter() - t0)
    return {"steps": n1 + n2 + n3 + 1, "wall_time": time.perf_counter() - t0}


def scene_servo_stage(spec, target, tol, unb_tol, max_steps):
    return servo(spec, target, tolerance=tol, unbalanced_tolerance=unb_tol, max_steps=max_steps)
