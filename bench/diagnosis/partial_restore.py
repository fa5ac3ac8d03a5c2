"""Probe (issue 16): can a REV run's scene be taken back to its start state in place, setting only what a run
changes (bodies, contacts, cell) through YADE's Python bindings, instead of YADE's ``stringToScene`` of the
whole scene, and give the same run on the same bits?

From the prepared 400-disc state S it runs one loading-only increment three times: after a full restore
(twice: the reference bits) and after the in-place restore of S into the scene that first run left. The
in-place restore sets every body's se3, velocity, angular velocity and momentum; the cell's hSize, refHSize,
trsf and velGrad; clears the contacts and re-creates S's real ones in their saved order
(``utils.createInteraction``, which sets the summation order of the forces), with their cellDist, iteration
stamps (shifted by the iterations run since, ``O.iter`` having no setter), normal and every settable field
of their physics; then a fresh engine list, as a restore has.

Prints which saved fields cannot be set and differ after the re-creation, the time of the in-place restore
against ``Rev.restore``, and the two runs' difference.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/partial_restore.py [--discs 400]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from yade_rev import Rev, RevSpec, live, omega, restore_gate
from yade_rev._finder import yade

GEOM = ("penetrationDepth", "shearInc", "normal", "contactPoint", "refR1", "refR2")
PHYS = ("cn_crit", "cn", "normalViscous", "tangensOfFrictionAngle", "ks", "shearForce", "kn", "normalForce")
CELL = ("trsf", "refHSize", "hSize", "prevHSize", "velGrad", "nextVelGrad", "prevVelGrad", "velGradChanged")


def snapshot() -> dict:
    """What a run changes, read from the live scene."""
    O = omega()
    bodies = [(b.state.se3, b.state.vel, b.state.angVel, b.state.angMom) for b in O.bodies]
    contacts = [
        (
            i.id1,
            i.id2,
            i.cellDist,
            i.iterMadeReal,
            i.iterBorn,
            {name: getattr(i.geom, name) for name in GEOM},
            {name: getattr(i.phys, name) for name in PHYS},
        )
        for i in O.interactions
    ]
    return {"iter": O.iter, "bodies": bodies, "contacts": contacts, "cell": {n: getattr(O.cell, n) for n in CELL}}


def _set(obj, name: str, value, unset: dict[str, int], prefix: str) -> None:
    """Set ``name``, or count it in ``unset`` when it has no setter and its value differs from the saved one."""
    try:
        setattr(obj, name, value)
    except AttributeError:
        if getattr(obj, name) != value:
            unset[prefix + name] = unset.get(prefix + name, 0) + 1


def restore_in_place(state: dict, spec: RevSpec) -> dict[str, int]:
    """Set the live scene back to ``state`` (a :func:`snapshot`); returns the saved fields left different."""
    O = omega()
    unset: dict[str, int] = {}
    for body, (se3, vel, ang_vel, ang_mom) in zip(O.bodies, state["bodies"], strict=True):
        s = body.state
        s.se3, s.vel, s.angVel, s.angMom = se3, vel, ang_vel, ang_mom
    for name in ("hSize", "refHSize", "trsf", "prevHSize", "prevVelGrad", "nextVelGrad", "velGradChanged", "velGrad"):
        _set(O.cell, name, state["cell"][name], unset, "cell.")
    shift = O.iter - state["iter"]
    O.interactions.clear()
    create = yade().utils.createInteraction
    for id1, id2, cell_dist, made_real, born, geom, phys in state["contacts"]:
        contact = create(id1, id2)
        _set(contact, "cellDist", cell_dist, unset, "")
        contact.iterMadeReal, contact.iterBorn = made_real + shift, born + shift
        for name, value in geom.items():
            _set(contact.geom, name, value, unset, "geom.")
        for name, value in phys.items():
            _set(contact.phys, name, value, unset, "phys.")
    restore_gate.replace_engines(spec)
    return unset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--discs", type=int, default=400)
    args = parser.parse_args()
    spec = RevSpec(n_discs=args.discs)
    spec = dataclasses.replace(spec, quasi_static=spec.quasi_static.loading_only())
    live.set_capacity(0)  # every Rev.restore is a stringToScene
    rev = Rev(spec)
    reference = rev.reference
    increment = np.array([[2e-4, 0.0], [0.0, -5e-4]])

    def run() -> np.ndarray:
        return np.array(rev.deform(increment, relax=False).P)

    started = time.perf_counter()
    rev.restore(reference)
    full_ms = (time.perf_counter() - started) * 1e3
    state = snapshot()
    first = run()
    rev.restore(reference)
    again = run()
    started = time.perf_counter()
    unset = restore_in_place(state, spec)
    in_place_ms = (time.perf_counter() - started) * 1e3
    in_place = run()
    print(f"{args.discs} discs, {len(state['contacts'])} contacts in the saved state")
    print(f"saved fields without a setter that differ after the in-place restore: {unset}")
    print(f"restore: Rev.restore {full_ms:.1f} ms, in place {in_place_ms:.1f} ms")
    print(f"two runs after a full restore bitwise equal: {np.array_equal(first, again)}")
    scale = float(np.max(np.abs(again)))
    print(
        f"run after the in-place restore bitwise equal: {np.array_equal(in_place, again)}; "
        f"max |dP| / |P| = {float(np.max(np.abs(in_place - again))) / scale:.2e}"
    )


if __name__ == "__main__":
    main()
