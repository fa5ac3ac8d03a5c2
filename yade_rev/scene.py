"""Building one REV scene in YADE: packing, materials, the engine list its effects ask for,
restoring a saved scene safely, and small readers of the live scene (stress, F, unbalanced force).

Everything here works on the live scene of YADE's singleton ``Omega``; :mod:`yade_rev.rev` decides
which state is live.

State files are code (YADE-NOTES, "Saved states are code"): a saved scene brings its own engine list (a
``PyRunner`` runs Python at every step), and ``stringToScene`` itself runs
``__builtins__.<label>=...`` for every engine label, so a crafted label runs Python during the load.
:func:`restore_payload` therefore (1) refuses, before YADE reads the bytes, a payload naming a class off
:data:`ALLOWED_CLASSES` (boost writes every polymorphic class's key ``yade::Name`` at its first object);
(2) loads it with an audit hook that refuses any Python compiled from a string except the canonical
label bindings; (3) replaces the engine list with :func:`engines_for` (bitwise the same trajectory:
the file's engines differ only in counters the collider resets); (4) checks the live scene's cell,
materials and a sample of bodies and interactions. The same hook guards every DEM step of a REV run.
"""

from __future__ import annotations

import builtins
import contextlib
import keyword
import math
import re
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

from yade_rev import live
from yade_rev._finder import omega, yade
from yade_rev.errors import PackingError, StateError, UnsafeStateError
from yade_rev.spec import RevSpec

#: Every class a REV scene of any spec holds: engines and functors, shapes, bounds, materials, states,
#: contact geometries and physics, the containers. A new engine or contact law must be added here
#: (tests/rev/test_state_security.py checks that every spec's engines are).
ALLOWED_CLASSES = frozenset(
    {
        "Scene", "Cell", "Body", "BodyContainer", "Interaction", "InteractionContainer", "EnergyTracker",
        "State", "Sphere", "Aabb", "FrictMat", "FrictViscoMat", "CohFrictMat",
        "ScGeom", "ScGeom6D", "FrictPhys", "FrictViscoPhys", "CohFrictPhys",
        "ForceResetter", "InsertionSortCollider", "Bo1_Sphere_Aabb", "InteractionLoop", "NewtonIntegrator",
        "Ig2_Sphere_Sphere_ScGeom", "Ig2_Sphere_Sphere_ScGeom6D",
        "Ip2_FrictMat_FrictMat_FrictPhys", "Ip2_FrictViscoMat_FrictViscoMat_FrictViscoPhys",
        "Ip2_CohFrictMat_CohFrictMat_CohFrictPhys",
        "Law2_ScGeom_FrictPhys_CundallStrack", "Law2_ScGeom_FrictViscoPhys_CundallStrackVisco",
        "Law2_ScGeom6D_CohFrictPhys_CohesionMoment",
        "BoundDispatcher", "IGeomDispatcher", "IPhysDispatcher", "LawDispatcher",
    }
)  # fmt: skip
#: Bodies and interactions whose classes are read back from the live scene after a restore.
LIVE_SAMPLE = 16
_CLASS_KEY = re.compile(rb"yade::([A-Za-z0-9_]+)")
_known: set[str] = set()
_guard = {"depth": 0, "installed": False, "refused": None}
_label_code: dict[str, Any] = {}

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


# -- restoring a saved scene safely ----------------------------------------------------------------
def class_inventory(payload: bytes) -> set[str]:
    """The YADE classes a serialised scene names (boost's class keys ``yade::Name``).

    boost reads a key as a length-prefixed string cut at its first NUL, so the bytes after a name may
    continue the identifier: every prefix that is a YADE class counts.
    """
    if not _known:
        _known.update(yade().system.childClasses("Serializable"), ("Serializable",))
    found: set[str] = set()
    for match in _CLASS_KEY.finditer(payload):
        token = match.group(1).decode()
        found.update(token[:k] for k in range(1, len(token) + 1) if token[:k] in _known)
    return found


def _is_label_binding(code: Any) -> bool:
    """Whether ``code`` is exactly YADE's ``__builtins__.L=Omega().labeledEngine('L')`` for a plain name
    L that shadows no Python builtin."""
    consts = getattr(code, "co_consts", ())
    label = consts[0] if consts else None
    if not (isinstance(label, str) and label.isascii() and label.isidentifier() and not keyword.iskeyword(label)):
        return False
    current = getattr(builtins, label, None)
    if current is not None and not type(current).__module__.startswith("yade"):
        return False
    if label not in _label_code:
        _label_code[label] = compile(
            f"__builtins__.{label}=Omega().labeledEngine('{label}')", "<string>", "exec", dont_inherit=True
        )
    return code == _label_code[label]


def _audit(event: str, args: tuple) -> None:
    # Only code compiled from a string: modules imported meanwhile come from files ("<frozen ...>" too).
    if (
        _guard["depth"]
        and event == "exec"
        and getattr(args[0], "co_filename", "<string>") == "<string>"
        and not _is_label_binding(args[0])
    ):
        names = sorted(getattr(args[0], "co_names", ()))
        if _guard["refused"] is None:  # the first is the scene's; then come YADE's error reports
            _guard["refused"] = names
        raise UnsafeStateError(f"refused to run Python from a REV scene (it names {names})")


@contextlib.contextmanager
def no_code() -> Iterator[None]:
    """While YADE works on a REV: no Python compiled from a string runs (a PyRunner, a crafted label);
    YADE's error for a refused one becomes an UnsafeStateError."""
    if not _guard["installed"]:
        sys.addaudithook(_audit)  # audit hooks cannot be removed: it does nothing outside this block
        _guard["installed"] = True
    _guard["depth"] += 1
    _guard["refused"] = None
    try:
        yield
    except (RuntimeError, UnsafeStateError):
        refused, _guard["refused"] = _guard["refused"], None
        if refused is None:
            raise
        raise UnsafeStateError(f"the scene tried to run Python (names {refused})") from None
    finally:
        _guard["depth"] -= 1


def reset() -> None:
    """``O.reset()``, which also deletes every scene but scene 0: :mod:`yade_rev.live` forgets its records."""
    omega().reset()
    live.scenes().forget_all()


def _refuse(source: str, what: str) -> UnsafeStateError:
    reset()  # nothing of a refused state stays live
    return UnsafeStateError(f"{source}: {what}: refused (a REV state holds only discs, contacts and its cell)")


def restore_payload(payload: bytes, spec: RevSpec, *, source: str = "state") -> None:
    """Make ``payload`` (``sceneToString`` bytes) the live scene, with ``spec``'s engine list.

    Raises UnsafeStateError naming the class or the code that a REV state may not hold.
    """
    bad = class_inventory(payload) - ALLOWED_CLASSES
    if bad:
        raise _refuse(source, f"the scene holds {sorted(bad)}, classes off the allow-list")
    O = omega()
    try:
        with no_code():
            O.stringToScene(payload)
    except UnsafeStateError as exc:
        raise _refuse(source, f"{exc} while loading: an engine label is Python") from None
    except RuntimeError as exc:
        reset()
        raise StateError(
            f"{source}: YADE cannot read the scene ({str(exc).splitlines()[0]}): a corrupt payload"
        ) from None
    if O.subStep != -1 or O.subStepping or len(O._nextEngines):
        raise _refuse(source, f"the scene was saved inside a step (subStep = {O.subStep}), expected -1")
    replace_engines(spec)
    bad = live_classes() - ALLOWED_CLASSES
    if bad:
        raise _refuse(source, f"the live scene holds {sorted(bad)}, classes off the allow-list")


def replace_engines(spec: RevSpec) -> None:
    """Give the live scene a fresh engine list for ``spec`` (a fresh collider: what a restore does)."""
    with no_code():
        omega().engines = engines_for(spec)


def live_classes(sample: int = LIVE_SAMPLE) -> set[str]:
    """Classes of the live scene: cell, engines and functors, every material, and the shape, state,
    material and bound of the first ``sample`` bodies and geometry and physics of ``sample`` contacts."""
    O = omega()
    found = {type(O.cell).__name__, *engine_names(), *(type(m).__name__ for m in O.materials)}
    bodies = O.bodies
    for k in range(min(sample, len(bodies))):
        b = bodies[k]
        found.update(type(x).__name__ for x in (b, b.shape, b.state, b.material, b.bound) if x is not None)
    for k, i in enumerate(O.interactions):
        if k >= sample:
            break
        found.update(type(x).__name__ for x in (i, i.geom, i.phys) if x is not None)
    return found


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
