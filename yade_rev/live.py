"""YADE scenes kept alive between REV runs, so that a run from a state this process has just saved (or
restored) does not restore it again.

A restore is YADE's ``stringToScene`` of the whole scene: 7-9 ms at 400 discs, about half of the
coupling's overhead over DEM stepping (bench/bench_coupling.py). But the state a Gauss point
commits is, most of the time, the last trial it ran, still live in the process that owns the point; and
YADE holds several scenes at once (``O.addScene``, ``O.switchToScene`` in 0.2 us). So each saved or
restored state is remembered with the scene that holds it, in up to ``capacity`` scenes, and a restore of
a state still live there is a switch to that scene and a fresh engine list.

How many scenes pay (bench/bench_live_scenes.py: 400 discs, increments of 1e-4, loading only): one, the
default. With one scene a homogeneous run, whose next increment starts from the trial accepted last,
skips half its restores (restore time -45 %, wall -13 %). More scenes keep several points' states live
(8 points with their own increments, 16 scenes: restore time -23 %), but a run in a scene other than the
last one used starts with cold caches: stepping and saves got 2-5 % slower, and the wall time moved by
-3 % to +2 % in two measurements: not worth the memory (about 1 MB a scene) by default.

Bitwise, not nearly. A saved state never holds YADE's potential contacts (pairs whose bounds overlap but
whose discs do not touch; ``InteractionContainer::preSave`` skips them), while the live container keeps
them among the real ones; a run from the live scene then meets new contacts in another order than the
same run from the restored state, sums their forces in another order, and ends ~1e-13 of |P| away
(bench/bench_state_check.py). :func:`drop_potential_contacts` erases them before every save: the live
scene is then the restored state, bit for bit (tests/rev/test_live_scenes.py, also over chains of runs
and with relaxation). A fresh engine list on both paths gives the collider the same start.

A remembered scene is trusted only while its fingerprint (iteration, time, body and contact counts, cell)
is the one recorded: code that steps or loads the current scene behind this module's back (a direct DEM,
a test) makes it miss, never reuse a changed scene.

``$YADE_REV_LIVE_SCENES`` sets the capacity (default 1; 0 restores every time and saves every run, as
before). A Gauss-point store raises the default to one scene per point it owns plus two
(:func:`yade_rev.pending.reserve`): its trials stay unsaved in their scenes until one is kept, which
halved the state switching of a rough-platen run (measured with bench/peer).
"""

from __future__ import annotations

import itertools
import logging
import os
import weakref
from dataclasses import dataclass

from yade_rev._finder import omega
from yade_rev.errors import SpecError

log = logging.getLogger(__name__)

DEFAULT_CAPACITY = 1
CAPACITY_ENV = "YADE_REV_LIVE_SCENES"


@dataclass
class _Slot:
    """One YADE scene and the state it is known to hold (bitwise), if any."""

    scene_id: int
    holds: weakref.ref | None = None
    fingerprint: tuple | None = None
    last_used: int = 0


def fingerprint() -> tuple:
    """What changes when the current scene is stepped or replaced: iteration, time, bodies, contacts, cell."""
    O = omega()
    cell = O.cell if O.periodic else None
    return (O.iter, O.time, len(O.bodies), len(O.interactions), None if cell is None else tuple(cell.hSize))


def drop_potential_contacts() -> None:
    """Erase the contacts a save leaves out (so that the live scene equals its restored copy, bitwise)."""
    omega().interactions.eraseNonReal()


def capacity_from_env() -> int:
    text = os.environ.get(CAPACITY_ENV, str(DEFAULT_CAPACITY))
    try:
        value = int(text)
    except ValueError:
        raise SpecError(f"${CAPACITY_ENV} = {text!r}: expected a whole number of scenes >= 0") from None
    if value < 0:
        raise SpecError(f"${CAPACITY_ENV} = {value}: expected a whole number of scenes >= 0")
    return value


class LiveScenes:
    """The process's YADE scenes and the REV state each one holds.

    :meth:`switch_to` makes a remembered state current (True) or tells the caller to restore it (False,
    after :meth:`claim` picked the scene to restore into); :meth:`remember` records the current scene as
    holding a state (after a restore or a save); :meth:`changing` forgets it (before a run steps it).
    """

    def __init__(self, capacity: int):
        if capacity < 0:
            raise SpecError(f"live scenes: capacity = {capacity}, expected >= 0")
        self.capacity = capacity
        self._slots: dict[int, _Slot] = {}
        self._clock = itertools.count(1)
        self.reused = 0  # restores skipped (a statistic for benchmarks and tests)

    def _current(self) -> _Slot:
        scene_id = omega().thisScene
        slot = self._slots.get(scene_id)
        if slot is None:
            slot = self._slots[scene_id] = _Slot(scene_id)
        return slot

    def _switch(self, scene_id: int) -> bool:
        """Make scene ``scene_id`` current; False (and every record forgotten) when it is gone: an
        ``O.reset()`` behind this module's back keeps only scene 0 (:func:`yade_rev.scene.reset` tells it)."""
        O = omega()
        O.switchToScene(scene_id)
        if O.thisScene == scene_id:
            return True
        log.debug("scene %d is gone (Omega was reset): forgetting the live scenes", scene_id)
        self.forget_all()
        return False

    def forget_all(self) -> None:
        """Omega was reset: only scene 0 is left, holding nothing."""
        self._slots = {}

    def switch_to(self, state: object) -> bool:
        """Make the scene holding ``state`` current, when one still does; False otherwise."""
        if self.capacity == 0:
            return False
        O = omega()
        for slot in list(self._slots.values()):
            if slot.holds is not None and slot.holds() is state:
                previous = O.thisScene
                if not self._switch(slot.scene_id):
                    return False
                if fingerprint() == slot.fingerprint:
                    slot.last_used = next(self._clock)
                    self.reused += 1
                    return True
                log.debug("scene %d was changed behind the live-scene record: restoring", slot.scene_id)
                slot.holds = None
                O.switchToScene(previous)
                return False
        return False

    def claim(self) -> None:
        """Make current a scene that may be overwritten: the current one or the most recently used of those
        holding nothing still referenced (warm memory: runs and saves in a cold scene measured 2-5 % slower),
        else a new one while under capacity, else the least recently used."""
        if self.capacity <= 1:
            self._current().holds = None
            return
        O = omega()
        current = self._current()
        free = [s for s in self._slots.values() if s.holds is None or s.holds() is None]
        if current in free:  # the scene in use stays in use: its memory is warm in the caches
            slot = current
        elif free:
            slot = max(free, key=lambda s: s.last_used)
        elif len(self._slots) < self.capacity:
            scene_id = O.addScene()
            slot = self._slots[scene_id] = _Slot(scene_id)
        else:
            slot = min(self._slots.values(), key=lambda s: s.last_used)
        if not self._switch(slot.scene_id):
            slot = self._current()
        slot.holds = None

    def remember(self, state: object) -> None:
        """The current scene holds ``state``, bitwise (just restored, or just saved after
        :func:`drop_potential_contacts`)."""
        if self.capacity == 0:
            return
        slot = self._current()
        slot.holds = weakref.ref(state)
        slot.fingerprint = fingerprint()
        slot.last_used = next(self._clock)

    def changing(self) -> None:
        """The current scene is about to be stepped: it no longer holds what it held."""
        if self.capacity:
            self._current().holds = None


_scenes: LiveScenes | None = None


def scenes() -> LiveScenes:
    """This process's live scenes (capacity from ``$YADE_REV_LIVE_SCENES`` on first use)."""
    global _scenes
    if _scenes is None:
        _scenes = LiveScenes(capacity_from_env())
    return _scenes


def set_capacity(capacity: int) -> LiveScenes:
    """Start over with ``capacity`` scenes (0: restore every time); the scenes YADE made stay allocated."""
    global _scenes
    old = _scenes
    _scenes = LiveScenes(capacity)
    if old is not None:  # reuse YADE's scenes already made rather than adding more
        for scene_id in old._slots:
            _scenes._slots[scene_id] = _Slot(scene_id)
    return _scenes
