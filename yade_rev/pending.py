"""Trial states saved only when they are kept: a run's end stays live, unsaved, in a YADE scene of its own.

A Newton iterate runs every Gauss point's increment from its committed state and must keep the state it
ends in, since any trial may become the committed one. But one trial a point and step is kept; the others
are dropped when the step commits. Saving each one (YADE's ``sceneToString``, 7.9 ms at 400 discs, more in
a loaded run) was, at the peer's loading rate, about half of the 24.5 ms of state switching per run against
16.5 ms of DEM stepping (12.2 ms of switching with this module, measured with bench/peer). So
:func:`advance` leaves the run's end in its scene (yade_rev.live remembers it there) and returns a
:class:`PendingState`; :func:`keep` makes the RevState when it is wanted: saved from that scene, bitwise
what a save right after the run gives (nothing touched the scene since: its fingerprint says so), or, when
the scene was reused for other runs, the same run made again from the same state, bitwise the same again
(every run starts from a restored state: yade_rev.rev). Only engines whose runs stay in a YADE scene defer
(``Rev``, with live scenes enabled); the others save at once.

A settling (coupling.settling) runs a committed state on at rest, window after window: :func:`run_on` runs the
windows in one live scene and saves only the last end (at the peer's rate, 2 DEM steps a window, a save
between windows was the most of a window's cost).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from yade_rev import live, restore_gate
from yade_rev.rev import Rev
from yade_rev.state import DeformResult, RevState


@dataclass(eq=False)
class PendingState:
    """A run's end, still unsaved in a live scene: the run (``origin``, ``dF``, ``n_steps``,
    ``quasi_static``) that makes it again."""

    origin: RevState
    dF: np.ndarray
    n_steps: int | None
    quasi_static: object | None

    @property
    def spec_key(self) -> str:
        """Its sample's key, as a RevState has one: the origin's."""
        return self.origin.spec_key


def defers(rev) -> bool:
    """Whether ``rev`` leaves its runs' ends unsaved: a YADE ``Rev`` with at least two live scenes (one
    scene would be reused by the very next run)."""
    return isinstance(rev, Rev) and live.scenes().capacity >= 2


def advance(
    rev, state: RevState, dF: np.ndarray, *, n_steps: int | None = None, quasi_static=None
) -> tuple[DeformResult, RevState | PendingState]:
    """``rev.advance(state, dF, keep_state=True)``, whose new state is a PendingState when ``rev`` defers."""
    if not defers(rev):
        return rev.advance(state, dF, keep_state=True, n_steps=n_steps, quasi_static=quasi_static)
    result, _ = rev.advance(state, dF, keep_state=False, n_steps=n_steps, quasi_static=quasi_static)
    pending = PendingState(state, np.array(dF, dtype=float), n_steps, quasi_static)
    live.scenes().remember(pending)
    return result, pending


def keep(rev, state: RevState | PendingState) -> tuple[RevState, DeformResult | None, float]:
    """The RevState of ``state`` (itself when it is one), the result of the run made again when its scene
    was reused (else None), and the seconds a save from its live scene took."""
    if not isinstance(state, PendingState):
        return state, None, 0.0
    started = time.perf_counter()
    if live.scenes().switch_to(state):
        saved = rev.save()
        return saved, None, time.perf_counter() - started
    result, saved = rev.advance(
        state.origin, state.dF, keep_state=True, n_steps=state.n_steps, quasi_static=state.quasi_static
    )
    return saved, result, 0.0


def run_on(rev, state: RevState | PendingState, *, n_steps: int, go_on, max_windows: int):
    """``state`` run on at dF = 0 by ``rev.run_at_rest(n_steps, go_on, max_windows)``, its end saved once:
    bitwise what ``advance(keep_state=True)`` window after window from ``keep(rev, state)`` gives.

    Returns the end's RevState, the windows' DeformResults, the runs made again to have ``state`` live (a
    pending one whose scene was reused: 0 or 1 DeformResult) and the seconds spent switching and saving.
    """
    if max_windows < 1:
        saved, rerun, save_time = keep(rev, state)
        return saved, [], [] if rerun is None else [rerun], save_time
    started, reruns = time.perf_counter(), []
    if not isinstance(state, PendingState):
        rev.restore(state)
    elif live.scenes().switch_to(state):
        restore_gate.replace_engines(rev.spec)  # what a restore of its saved state does
    else:
        result, _ = rev.advance(
            state.origin, state.dF, keep_state=False, n_steps=state.n_steps, quasi_static=state.quasi_static
        )
        reruns.append(result)
    switch_time = time.perf_counter() - started - sum(result.wall_time for result in reruns)
    windows = rev.run_at_rest(n_steps, go_on, max_windows)
    started = time.perf_counter()
    saved = rev.save()
    return saved, windows, reruns, switch_time + time.perf_counter() - started


def reserve(n_points: int) -> None:
    """Enough live scenes for one pending trial per Gauss point of this process (``n_points``), one scene
    for runs that keep nothing (tangent offsets, drifts) and one more; $YADE_REV_LIVE_SCENES = 0 (restore
    every time, save every run) is left alone. About 1 MB a scene at 400 discs."""
    wanted = n_points + 2
    if 0 < live.scenes().capacity < wanted:
        live.set_capacity(wanted)
