"""Closed-form references of limit analysis for the footing and the retaining wall, from a friction angle
measured by the project's own direct DEM.

Sign and stress conventions as everywhere in ``cases``: compression positive, p' = (s1 + s2) / 2 and
q = |s1 - s2| of the principal 2D stresses, so that at a state of stress ratio eta = q / p' the mobilised
Mohr-Coulomb friction angle is sin(phi) = (s1 - s2) / (s1 + s2) = eta / 2.
"""

from __future__ import annotations

import math

from cases.errors import CaseError


def friction_angle(stress_ratio: float) -> float:
    """The friction angle (radians) mobilised at a stress ratio q / p' (0 <= q / p' < 2 in 2D)."""
    if not (math.isfinite(stress_ratio) and 0.0 <= stress_ratio < 2.0):
        raise CaseError(f"stress ratio q/p' = {stress_ratio!r}: a 2D friction angle needs 0 <= q/p' < 2")
    return math.asin(0.5 * stress_ratio)


def _check_angle(phi: float) -> None:
    if not (math.isfinite(phi) and 0.0 <= phi < 0.5 * math.pi):
        raise CaseError(f"friction angle {phi!r} rad: expected 0 <= phi < pi/2")


def passive_coefficient(phi: float) -> float:
    """Rankine's passive earth-pressure coefficient K_p = (1 + sin phi) / (1 - sin phi): the horizontal stress
    on a smooth wall pushed into a weightless backfill under a surcharge q0 is K_p q0 at failure."""
    _check_angle(phi)
    return (1.0 + math.sin(phi)) / (1.0 - math.sin(phi))


def bearing_capacity_factor(phi: float) -> float:
    """Prandtl's N_q = exp(pi tan phi) K_p: a strip footing on a weightless, cohesionless layer under a
    surcharge q0 fails at the mean pressure q_u = q0 N_q (rough or smooth: the weightless layer's N_q is the
    same for both)."""
    return math.exp(math.pi * math.tan(phi)) * passive_coefficient(phi)
