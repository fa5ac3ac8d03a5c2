"""The gate every restore of a saved REV scene passes: the classes a scene may hold, no Python run.

State files are code (YADE-NOTES, "Saved states are code"): a saved scene brings its own engine list (a
``PyRunner`` runs Python at every step), and ``stringToScene`` itself runs
``__builtins__.<label>=...`` for every engine label, so a crafted label runs Python during the load.
:func:`restore_payload` therefore (1) refuses, before YADE reads the bytes, a payload naming a class off
:data:`ALLOWED_CLASSES` (boost writes every polymorphic class's key ``yade::Name`` at its first object);
(2) loads it with an audit hook that refuses any Python compiled from a string except the canonical
label bindings; (3) replaces the engine list with :func:`yade_rev.scene.engines_for` (bitwise the same
trajectory: the file's engines differ only in counters the collider resets); (4) checks the live scene's
cell, materials and a sample of bodies and interactions. The same hook (:func:`no_code`) guards every DEM
step of a REV run.
"""

from __future__ import annotations

import builtins
import contextlib
import keyword
import re
import sys
from collections.abc import Iterator
from typing import Any

from yade_rev._finder import omega, yade
from yade_rev.errors import StateError, UnsafeStateError
from yade_rev.scene import engine_names, engines_for, reset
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
