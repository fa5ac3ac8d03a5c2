"""Live scenes (yade_rev.live): a run from a state still live in a scene is bitwise the run from the state
restored, and the restore is skipped only when the scene is unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from tests.rev.helpers import INCREMENTS
from yade_rev import Rev, SpecError, live, omega


def _chain(rev: Rev) -> tuple[list[np.ndarray], float]:
    """A main run and a perturbation from each new state (as a Newton iterate does); stresses, restore time."""
    state, stresses, restore_time = rev.reference, [], 0.0
    for increment in INCREMENTS:
        result, state = rev.advance(state, increment)
        perturbed, _ = rev.advance(state, 0.1 * increment, keep_state=False)
        stresses += [result.P, perturbed.P]
        restore_time += result.restore_time + perturbed.restore_time
    return stresses, restore_time


@pytest.mark.parametrize("relaxed", [False, True], ids=["loading-only", "relaxed"])
def test_live_runs_are_bitwise_the_restored_runs(loading_rev, rev100, capacity, relaxed):
    rev = rev100 if relaxed else loading_rev
    capacity(0)
    restored, _ = _chain(rev)
    for slots in (1, 16):
        scenes = capacity(slots)
        reused, _ = _chain(rev)
        assert scenes.reused == len(INCREMENTS), f"{slots} scenes: {scenes.reused} restores skipped"
        for k, (a, b) in enumerate(zip(restored, reused, strict=True)):
            apart = np.abs(a - b).max() / np.abs(a).max()
            assert np.array_equal(a, b), f"run {k}, {slots} scenes: apart by {apart:.1e}"


def test_without_dropping_potential_contacts_the_live_run_differs(loading_rev, capacity, monkeypatch):
    """Companion: the erase before a save is what makes the live scene the restored state."""
    capacity(0)
    restored, _ = _chain(loading_rev)
    monkeypatch.setattr(live, "drop_potential_contacts", lambda: None)
    capacity(16)
    reused, _ = _chain(loading_rev)
    assert not all(np.array_equal(a, b) for a, b in zip(restored, reused, strict=True))


def test_a_scene_changed_behind_the_record_is_restored(loading_rev, capacity):
    scenes = capacity(16)
    _, state = loading_rev.advance(loading_rev.reference, INCREMENTS[0])
    omega().step()  # someone else steps the live scene
    expected, _ = loading_rev.advance(loading_rev.reference, INCREMENTS[0])  # the same state, run afresh
    again, _ = loading_rev.advance(state, INCREMENTS[1], keep_state=False)
    assert scenes.reused == 0
    capacity(0)
    restored, _ = loading_rev.advance(state, INCREMENTS[1], keep_state=False)
    assert np.array_equal(again.P, restored.P)
    assert np.array_equal(expected.P, state.P)


def test_states_of_several_points_stay_live_side_by_side(loading_rev, capacity):
    """Two states saved one after the other are both reused (two scenes), each bitwise."""
    scenes = capacity(16)
    _, first = loading_rev.advance(loading_rev.reference, INCREMENTS[0])
    _, second = loading_rev.advance(loading_rev.reference, INCREMENTS[1])
    live_runs = [loading_rev.advance(s, INCREMENTS[2], keep_state=False)[0].P for s in (first, second)]
    assert scenes.reused == 2
    capacity(0)
    for s, P in zip((first, second), live_runs, strict=True):
        assert np.array_equal(loading_rev.advance(s, INCREMENTS[2], keep_state=False)[0].P, P)


def test_capacity_from_the_environment_is_checked(monkeypatch):
    monkeypatch.setenv(live.CAPACITY_ENV, "3")
    assert live.capacity_from_env() == 3
    for bad in ("-1", "many"):
        monkeypatch.setenv(live.CAPACITY_ENV, bad)
        with pytest.raises(SpecError, match=live.CAPACITY_ENV):
            live.capacity_from_env()
