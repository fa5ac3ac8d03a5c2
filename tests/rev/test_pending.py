"""Trials saved only when kept (yade_rev.pending): the state kept later is bitwise the state a save right
after the run gives, from its live scene or, when that scene was reused, from the run made again; and a
Gauss-point store that defers its saves commits the same states as one that saves every run.

"Bitwise the same state" is checked as YADE can: the same F and P, and the same P after a further run from
each, restored from its bytes. The bytes themselves are not compared: two saves of one scene already differ
in 6 bytes near the start of the payload (a timing value of YADE's Scene)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coupling.protocol import Evaluate, Setup
from coupling.store import GaussPointStore
from tests.rev.helpers import INCREMENTS
from yade_rev import Rev, RevState, live, pending


def _saved_at_once(rev: Rev, increment: np.ndarray) -> RevState:
    return rev.advance(rev.reference, increment, keep_state=True)[1]


def _same_state(rev: Rev, a: RevState, b: RevState) -> None:
    """The same F and P, and bitwise the same P after the same run from each, both restored from bytes."""
    np.testing.assert_array_equal(a.F, b.F)
    np.testing.assert_array_equal(a.P, b.P)
    scenes = live.scenes()
    live.set_capacity(0)
    try:
        after = [rev.advance(RevState.from_bytes(s.to_bytes()), INCREMENTS[2], keep_state=False)[0].P for s in (a, b)]
    finally:
        live.set_capacity(scenes.capacity)
    np.testing.assert_array_equal(after[0], after[1])


# Other pending runs in between, each held (so each keeps its scene): 2 leave the state's scene alone; 20 use
# every scene the process has (set_capacity keeps the scenes YADE made before, up to 16 in this suite).
@pytest.mark.parametrize("slots, between, reran", [(8, 2, False), (2, 20, True)], ids=["scene-live", "scene-reused"])
def test_a_kept_pending_state_is_bitwise_the_state_saved_at_once(loading_rev, capacity, slots, between, reran):
    rev = loading_rev
    capacity(0)
    expected = _saved_at_once(rev, INCREMENTS[0])
    capacity(slots)
    result, state = pending.advance(rev, rev.reference, INCREMENTS[0])
    assert isinstance(state, pending.PendingState)
    np.testing.assert_array_equal(result.P, expected.P)
    held = [pending.advance(rev, rev.reference, INCREMENTS[1 + k % 2])[1] for k in range(between)]
    kept, rerun, _ = pending.keep(rev, state)
    assert (rerun is not None) == reran
    # The kept state is the live scene's now: the next run from it skips its restore.
    before = live.scenes().reused
    rev.advance(kept, INCREMENTS[1], keep_state=False)
    assert live.scenes().reused == before + 1
    _same_state(rev, kept, expected)
    assert len(held) == between


def test_without_live_scenes_a_run_is_saved_at_once(loading_rev, capacity):
    capacity(0)
    _, state = pending.advance(loading_rev, loading_rev.reference, INCREMENTS[0])
    assert isinstance(state, RevState)
    assert pending.keep(loading_rev, state) == (state, None, 0.0)


def _windows_by_advance(rev: Rev, state: RevState, n_steps: int, n_windows: int) -> list[RevState]:
    """The ends of ``n_windows`` runs of ``n_steps`` at dF = 0, each saved, one after the other from ``state``."""
    ends = []
    for _ in range(n_windows):
        state = rev.advance(state, np.zeros((2, 2)), keep_state=True, n_steps=n_steps)[1]
        ends.append(state)
    return ends


# The settling windows (coupling.settling's Settling._run_on) from a pending end still live, one whose scene was
# reused, and a saved state (no live scenes).
@pytest.mark.parametrize(
    "slots, between, reran", [(8, 2, False), (2, 20, True), (0, 0, False)], ids=["live", "reused", "saved"]
)
def test_run_on_is_bitwise_the_windows_run_by_advance_with_one_save(
    loading_rev, capacity, monkeypatch, slots, between, reran
):
    rev, n_steps = loading_rev, 2
    capacity(0)
    start = _saved_at_once(rev, INCREMENTS[0])
    expected = _windows_by_advance(rev, start, n_steps, 3)
    capacity(slots)
    state = pending.advance(rev, rev.reference, INCREMENTS[0])[1]
    held = [pending.advance(rev, rev.reference, INCREMENTS[1 + k % 2])[1] for k in range(between)]
    saves, original = [], Rev.save
    monkeypatch.setattr(Rev, "save", lambda self: saves.append(1) or original(self))
    seen = []
    end, windows, reruns, switch_time = pending.run_on(
        rev, state, n_steps=n_steps, go_on=lambda result: seen.append(result) or len(seen) < 3, max_windows=5
    )
    assert len(windows) == 3 and windows == seen and len(reruns) == int(reran) and len(held) == between
    for window, saved in zip(windows, expected, strict=True):
        np.testing.assert_array_equal(window.P, saved.P)
    assert len(saves) == 1 and switch_time > 0  # advance window after window saved three times
    _same_state(rev, end, expected[-1])


def test_run_on_without_windows_keeps_the_state(loading_rev, capacity):
    capacity(8)
    state = pending.advance(loading_rev, loading_rev.reference, INCREMENTS[0])[1]
    end, windows, reruns, _ = pending.run_on(loading_rev, state, n_steps=2, go_on=lambda result: True, max_windows=0)
    assert (windows, reruns) == ([], [])
    capacity(0)
    _same_state(loading_rev, end, _saved_at_once(loading_rev, INCREMENTS[0]))


def _store_steps(spec, cache_dir: str) -> tuple[dict, dict]:
    """Three Gauss points of their own (no dedupe), two steps of two Newton iterates each with their own
    increments, one tangent offset per iterate (a run that keeps nothing); the committed keys and bytes."""
    store = GaussPointStore(worker=0)
    store.setup(Setup(gauss_points=(0, 1, 2), spec=spec.to_dict(), cache_dir=cache_dir))
    for step in range(2):
        for fraction in (0.5, 1.0):
            increments = np.array([fraction * (1 + 0.5 * g) * INCREMENTS[step] for g in range(3)])
            offsets = np.array([1e-4 * np.eye(2)])
            store.evaluate(Evaluate(gauss_points=(0, 1, 2), increments=increments, offsets=offsets, dedupe=False))
        store.commit()
    reply = store.export_states()
    return reply.keys, reply.states


def test_a_store_that_defers_its_saves_commits_the_same_bytes(spec100, cache_dir, capacity, monkeypatch):
    spec = dataclasses.replace(spec100, quasi_static=spec100.quasi_static.loading_only())
    saves = []
    original = Rev.save

    def counting_save(self):
        saves.append(1)
        return original(self)

    monkeypatch.setattr(Rev, "save", counting_save)
    capacity(0)
    keys_at_once, states_at_once = _store_steps(spec, str(cache_dir))
    saved_at_once, saves[:] = len(saves), []
    capacity(1)  # the default: the store reserves what it needs
    keys, states = _store_steps(spec, str(cache_dir))
    assert keys == keys_at_once and states.keys() == states_at_once.keys()
    rev = Rev(spec, cache_dir=cache_dir)
    for key, blob in states.items():
        _same_state(rev, RevState.from_bytes(blob), RevState.from_bytes(states_at_once[key]))
    # 12 main runs, every one saved at once; deferred, one save a point and step.
    assert saved_at_once == 12 and len(saves) == 6
