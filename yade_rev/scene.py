"""Building one REV scene in YADE: packing, materials, the engine list its effects ask for, and small
readers of the live scene (stress, F, unbalanced force).

Everything here works on the live scene of YADE's singleton ``Omega``; :mod:`yade_rev.rev` decides
which state is live, and a saved scene becomes live only through :mod:`yade_rev.restore_gate`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from yade_rev import live
from yade_rev._finder import omega, yade
from yade_rev.errors import PackingError
from yade_rev.spec import RevSpec

#: Packing fraction of the random (non-overlapping) initial cloud.
INITIAL_PACKING_FRACTION = 0.40


def to_matrix3(a: np.ndarray) -> Any:
    """A (2, 2) array as a YADE Matrix3 with zero z row and column."""
    m = np.zeros((3, 3))
    m[:2, :2] = a
    return yade().Matrix3(*m.ravel().tolist())


def from_matrix3(m: Any) -> np.ndarray:
    """The in-plane (2, 2) block of a YADE Matrix3."""
    return np.array([[m[0, 0], m[0, 1]], [m[1, 0], m[1, 1]]], dtype=float)


# -- the engine list -------------------------------------------------------------------------------
def contact_functors(spec: RevSpec) -> tuple[list[Any], list[Any], list[Any]]:
    """The geometry, physics and law functors of the effects in ``spec``.

    - "normal_damping" (with or without friction): FrictViscoMat, whose Ip2 takes kn and kRatio
      exactly and whose law adds c_n = betan * 2 sqrt(m_eff k_n).
    - friction only, or neither: FrictMat with Ip2_FrictMat_FrictMat_FrictPhys(kn, ks) (exact).
    - "rolling_resistance" / "cohesion": CohFrictMat (one material per disc, young = k_n / R so that
      YADE's 2 E1 R1 E2 R2 / (E1 R1 + E2 R2) is exactly k_n) with the 6D geometry and CohesionMoment law.
    """
    w = yade().wrapper
    if spec.uses_cohfrict:
        ip2 = w.Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(
            setCohesionNow=False, setCohesionOnNewContacts=False, label="ip2"
        )
        law = w.Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True, label="law")
        return [w.Ig2_Sphere_Sphere_ScGeom6D()], [ip2], [law]
    if "normal_damping" in spec.effects:
        ip2 = w.Ip2_FrictViscoMat_FrictViscoMat_FrictViscoPhys(kn=spec.k_n, kRatio=spec.kt_kn, label="ip2")
        law = w.Law2_ScGeom_FrictViscoPhys_CundallStrackVisco(label="law")
        return [w.Ig2_Sphere_Sphere_ScGeom()], [ip2], [law]
    ip2 = w.Ip2_FrictMat_FrictMat_FrictPhys(kn=spec.k_n, ks=spec.k_t, label="ip2")
    law = w.Law2_ScGeom_FrictPhys_CundallStrack(label="law")
    return [w.Ig2_Sphere_Sphere_ScGeom()], [ip2], [law]


def engines_for(spec: RevSpec, *, damping: float | None = None) -> list[Any]:
    """Exactly the engines the spec's effects need: no gravity, no recorders, no Python engines."""
    w = yade().wrapper
    ig2, ip2, law = contact_functors(spec)
    return [
        w.ForceResetter(),
        w.InsertionSortCollider([w.Bo1_Sphere_Aabb()], label="collider"),
        w.InteractionLoop(ig2, ip2, law, label="interactions"),
        w.NewtonIntegrator(damping=spec.numerical_damping if damping is None else damping, label="newton"),
    ]


def engine_names(engines: list[Any] | None = None) -> list[str]:
    """Class names of the engines and of the InteractionLoop's functors, in order."""
    engines = omega().engines if engines is None else engines
    names: list[str] = []
    for e in engines:
        names.append(type(e).__name__)
        if type(e).__name__ == "InteractionLoop":
            names += [type(f).__name__ for f in e.geomDispatcher.functors]
            names += [type(f).__name__ for f in e.physDispatcher.functors]
            names += [type(f).__name__ for f in e.lawDispatcher.functors]
        if type(e).__name__ == "InsertionSortCollider":
            names += [type(f).__name__ for f in e.boundDispatcher.functors]
    return names


def make_material(spec: RevSpec, radius: float, friction: float) -> Any:
    w = yade().wrapper
    angle = math.atan(friction)
    if spec.uses_cohfrict:
        rolling = "rolling_resistance" in spec.effects
        return w.CohFrictMat(
            young=spec.k_n / radius,
            poisson=spec.kt_kn,
            frictionAngle=angle,
            density=spec.density,
            isCohesive="cohesion" in spec.effects,
            normalCohesion=spec.cohesion,
            shearCohesion=spec.cohesion,
            momentRotationLaw=rolling,
            alphaKr=spec.rolling_stiffness if rolling else 0.0,
            etaRoll=spec.rolling_friction if rolling else -1.0,
        )
    if "normal_damping" in spec.effects:
        return w.FrictViscoMat(frictionAngle=angle, betan=spec.damping_ratio, density=spec.density)
    return w.FrictMat(frictionAngle=angle, density=spec.density)


def reset() -> None:
    """``O.reset()``, which also deletes every scene but scene 0: :mod:`yade_rev.live` forgets its records."""
    omega().reset()
    live.scenes().forget_all()


# -- the packing -------------------------------------------------------------------------------------
def random_cloud(spec: RevSpec) -> tuple[np.ndarray, np.ndarray, float]:
    """Non-overlapping random discs in a square periodic cell (random sequential addition, seeded).

    Returns centres (n, 2), radii (n,), cell side. Radii uniform in [a/2 * ratio, a/2], placed largest first.
    """
    rng = np.random.default_rng(spec.seed)
    r_min, r_max = spec.radius_range
    radii = np.sort(rng.uniform(r_min, r_max, spec.n_discs))[::-1]
    side = math.sqrt(float(np.sum(math.pi * radii**2)) / INITIAL_PACKING_FRACTION)
    centres = np.empty((spec.n_discs, 2))
    for i, r in enumerate(radii):
        for _attempt in range(100_000):
            c = rng.uniform(0.0, side, 2)
            d = centres[:i] - c
            d -= side * np.round(d / side)
            if i == 0 or np.all(np.einsum("ij,ij->i", d, d) > (radii[:i] + r) ** 2):
                centres[i] = c
                break
        else:  # pragma: no cover - at packing fraction 0.4 this never happens
            raise PackingError(f"could not place disc {i} of {spec.n_discs}")
    return centres, radii, side


def build_scene(spec: RevSpec, *, friction: float = 0.0, damping: float = 0.2) -> None:
    """Reset Omega and build the loose random sample of ``spec`` in the live scene."""
    y = yade()
    utils = y.utils
    reset()
    O = omega()
    O.periodic = True
    centres, radii, side = random_cloud(spec)
    O.cell.setBox(side, side, spec.cell_depth)
    z = 0.5 * spec.cell_depth
    shared = None if spec.uses_cohfrict else make_material(spec, radii[0], friction)
    if shared is not None:
        O.materials.append(shared)
    for c, r in zip(centres, radii, strict=True):
        mat = shared if shared is not None else make_material(spec, float(r), friction)
        if shared is None:
            O.materials.append(mat)
        b = utils.sphere(y.Vector3(float(c[0]), float(c[1]), z), float(r), material=mat)
        b.state.blockedDOFs = "zXY"
        mass = spec.density * math.pi * float(r) ** 2  # a disc per unit out-of-plane length
        b.state.mass = mass
        inertia = 0.5 * mass * float(r) ** 2
        b.state.inertia = y.Vector3(inertia, inertia, inertia)
        O.bodies.append(b)
    O.engines = engines_for(spec, damping=damping)
    O.dt = spec.timestep


# -- readers of the live scene ------------------------------------------------------------------
def cell_area() -> float:
    h = omega().cell.hSize
    return abs(h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0])


def cauchy_stress() -> np.ndarray:
    """2D Cauchy stress of the live scene (tension positive, force per length): getStress * Lz."""
    O = omega()
    s = from_matrix3(yade().utils.getStress())
    s = 0.5 * (s + s.T)
    return s * O.cell.hSize[2, 2]


def deformation_gradient() -> np.ndarray:
    return from_matrix3(omega().cell.trsf)


def unbalanced() -> float:
    return float(yade().utils.unbalancedForce())


def set_velgrad(L: np.ndarray) -> None:
    omega().cell.velGrad = to_matrix3(L)


def set_friction(mu: float) -> None:
    """Set the friction coefficient on every material and on every existing contact."""
    O = omega()
    angle = math.atan(mu)
    for m in O.materials:
        m.frictionAngle = angle
    for i in O.interactions:
        if i.isReal:
            i.phys.tangensOfFrictionAngle = mu
