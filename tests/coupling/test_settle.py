"""Settling a drifting REV (coupling.DemSettings' settle_drift): a committed state whose stress drifts at rest
by more than settle_drift x |P| is replaced by the end of its drift run before the step's trials start from it.

One Gauss point of a 64-disc REV that does not relax, on the in-process pool: loaded by one increment, it
drifts when run on at a fixed F (a dynamic state), so a tiny settle_drift settles it and a large one does not.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coupling import DemMaterial, DemSettings
from coupling.errors import CouplingSettingsError
from yade_rev import Rev, RevState


@pytest.fixture(scope="module")
def loading_spec(small_spec):
    return dataclasses.replace(small_spec, quasi_static=small_spec.quasi_static.loading_only())


def _loaded(spec, cache, settle_drift: float, settle_windows: int = 1) -> DemMaterial:
    """The material after one committed compression increment (its at-rest trial not yet asked)."""
    settings = DemSettings(tangent="secant", settle_drift=settle_drift, settle_windows=settle_windows)
    material = DemMaterial(spec, 1, settings, pool="inprocess", cache_dir=cache)
    material.evaluate(np.diag([1.0 + 4e-4, 1.0 - 1e-3])[None], tangent=False)
    material.commit()
    return material


def test_a_drifting_state_is_replaced_by_its_drift_runs_end(loading_spec, rev_cache):
    with _loaded(loading_spec, rev_cache, settle_drift=1e-12) as material:
        keys, states = material.export_states()
        committed = RevState.from_bytes(states[keys[0]])
        F = material.committed_F.copy()
        P_rest, _ = material.evaluate(F, tangent=False)  # zero increment: the committed state's own P
        assert material.stats.last.settled == 1
        settled_keys, settled_states = material.export_states()
    # The drift run by hand: the committed state run on at F fixed for min_steps.
    rev = Rev(loading_spec, cache_dir=rev_cache)
    n_steps = loading_spec.quasi_static.n_steps(np.eye(2))
    result, _ = rev.advance(committed, np.zeros((2, 2)), keep_state=False, n_steps=n_steps)
    assert np.abs(result.P - committed.P).max() > 0  # it does drift
    np.testing.assert_array_equal(P_rest[0], result.P)  # bitwise its drift run's end
    assert settled_keys[0] != keys[0]
    np.testing.assert_array_equal(RevState.from_bytes(settled_states[settled_keys[0]]).P, result.P)


def _windows_at_rest(spec, cache, committed: RevState, n_windows: int) -> list:
    """The ends of ``n_windows`` runs of min_steps at F fixed, one after the other from ``committed``."""
    rev = Rev(spec, cache_dir=cache)
    n_steps = spec.quasi_static.n_steps(np.eye(2))
    state, ends = committed, []
    for _ in range(n_windows):
        _, state = rev.advance(state, np.zeros((2, 2)), keep_state=True, n_steps=n_steps)
        ends.append(state)
    return ends


def _settling(
    spec, cache, settle_drift: float, settle_windows: int, drift_floor: bool = False
) -> tuple[DemMaterial, RevState]:
    """A settling material resumed from one compression increment committed without settling, and that
    committed state (so that it does not depend on the settling settings)."""
    with _loaded(spec, cache, settle_drift=0.0) as plain:
        states, committed_F = plain.export_states(), plain.committed_F.copy()
    settings = DemSettings(
        tangent="secant", settle_drift=settle_drift, settle_windows=settle_windows, drift_floor=drift_floor
    )
    material = DemMaterial(spec, 1, settings, pool="inprocess", cache_dir=cache, states=states, committed_F=committed_F)
    return material, RevState.from_bytes(states[1][states[0][0]])


def test_settle_windows_run_on_while_the_last_window_drifts(loading_spec, rev_cache):
    """settle_windows = 3, every window drifting above settle_drift |P|: the settled state is bitwise the
    third window's end at F fixed, in three runs and one settling."""
    material, committed = _settling(loading_spec, rev_cache, settle_drift=1e-12, settle_windows=3)
    with material:
        P_rest, _ = material.evaluate(material.committed_F.copy(), tangent=False)
        assert (material.stats.last.settled, material.stats.last.runs) == (1, 3)
    ends = _windows_at_rest(loading_spec, rev_cache, committed, 3)
    for before, after in zip([committed, *ends[:-1]], ends, strict=True):
        assert np.abs(after.P - before.P).max() > 1e-12 * np.abs(committed.P).max()  # every window drifts
    np.testing.assert_array_equal(P_rest[0], ends[-1].P)


def test_a_settled_states_drift_floor_is_its_last_window_without_a_run_of_its_own(loading_spec, rev_cache):
    """With the drift floor (floor_acceptance's), the settled state's noise is the drift of the window that ended
    at it: three windows, three runs (a drift run of the settled state made it four), and the at-rest trial's
    noise is bitwise |P_3 - P_2| of the windows run by hand."""
    material, committed = _settling(loading_spec, rev_cache, settle_drift=1e-12, settle_windows=3, drift_floor=True)
    with material:
        P_rest, _ = material.evaluate(material.committed_F.copy(), tangent=False)
        assert (material.stats.last.settled, material.stats.last.runs) == (1, 3)
        noise = material.stress_noise()
    ends = _windows_at_rest(loading_spec, rev_cache, committed, 3)
    np.testing.assert_array_equal(P_rest[0], ends[-1].P)
    np.testing.assert_array_equal(noise[0], np.abs(ends[-1].P - ends[-2].P))
    assert noise[0].max() > 0


def _window_drifts(spec, cache, n_windows: int) -> tuple[RevState, list, list[float]]:
    """A committed compression increment (made without settling), the ends of ``n_windows`` windows at rest
    from it, and each window's drift relative to the committed state's largest |P| entry."""
    with _loaded(spec, cache, settle_drift=0.0) as plain:
        keys, states = plain.export_states()
    committed = RevState.from_bytes(states[keys[0]])
    ends = _windows_at_rest(spec, cache, committed, n_windows)
    scale = np.abs(committed.P).max()
    return (
        committed,
        ends,
        [np.abs(a.P - b.P).max() / scale for b, a in zip([committed, *ends[:-1]], ends, strict=True)],
    )


def test_settle_windows_stop_after_the_first_window_at_rest(loading_spec, rev_cache):
    """A settle_drift below the first window's drift but at or above a later one's: the settling stops after
    that window, well before the 10 allowed."""
    _, ends, drifts = _window_drifts(loading_spec, rev_cache, 4)
    settle_drift = min(drifts[1:]) * (1 + 1e-9)
    if not settle_drift < drifts[0]:
        pytest.skip(f"this sample's first window drifts the least ({drifts}): no threshold to test")
    expected = next(k for k, d in enumerate(drifts) if d <= settle_drift)  # index of the last window run
    material, _ = _settling(loading_spec, rev_cache, settle_drift=settle_drift, settle_windows=10)
    with material:
        P_rest, _ = material.evaluate(material.committed_F.copy(), tangent=False)
        assert (material.stats.last.settled, material.stats.last.runs) == (1, expected + 1)
    assert expected >= 1
    np.testing.assert_array_equal(P_rest[0], ends[expected].P)


def test_a_drift_that_dies_out_within_the_first_window_is_a_transient_not_a_collapse(loading_spec, rev_cache):
    """A settle_drift below the first window's drift and at or above the second's: with several windows allowed
    the state stays as it is (the loading's own transient; adopting the run would relax it), in two runs; with
    one window allowed the first window alone decides and the state is its end."""
    committed, ends, drifts = _window_drifts(loading_spec, rev_cache, 2)
    settle_drift = drifts[1] * (1 + 1e-9)
    if not settle_drift < drifts[0]:
        pytest.skip(f"this sample's second window drifts more than its first ({drifts}): no transient to test")
    material, _ = _settling(loading_spec, rev_cache, settle_drift=settle_drift, settle_windows=10)
    with material:
        P_rest, _ = material.evaluate(material.committed_F.copy(), tangent=False)
        assert (material.stats.last.settled, material.stats.last.runs) == (0, 2)
    np.testing.assert_array_equal(P_rest[0], committed.P)
    material, _ = _settling(loading_spec, rev_cache, settle_drift=settle_drift, settle_windows=1)
    with material:
        P_rest, _ = material.evaluate(material.committed_F.copy(), tangent=False)
        assert material.stats.last.settled == 1
    np.testing.assert_array_equal(P_rest[0], ends[0].P)


def test_a_state_drifting_less_than_settle_drift_stays(loading_spec, rev_cache):
    with _loaded(loading_spec, rev_cache, settle_drift=0.9) as material:
        keys, states = material.export_states()
        P_rest, _ = material.evaluate(material.committed_F.copy(), tangent=False)
        assert material.stats.last.settled == 0
        np.testing.assert_array_equal(P_rest[0], RevState.from_bytes(states[keys[0]]).P)
        assert material.export_states()[0] == keys


def test_a_settled_state_is_not_settled_again_within_its_step(loading_spec, rev_cache):
    """A cut step (revert) keeps the settled state as the committed one and does not run it on again."""
    with _loaded(loading_spec, rev_cache, settle_drift=1e-12) as material:
        F = material.committed_F.copy()
        P_first, _ = material.evaluate(F, tangent=False)
        material.revert()
        P_again, _ = material.evaluate(F, tangent=False)
        assert material.stats.last.settled == 0
        np.testing.assert_array_equal(P_first, P_again)


def test_settle_drift_must_be_a_fraction():
    with pytest.raises(CouplingSettingsError, match=r"settle_drift must be finite and >= 0, got -0\.1"):
        DemSettings(settle_drift=-0.1)
    with pytest.raises(CouplingSettingsError, match=r"settle_windows must be an int >= 1, got 0"):
        DemSettings(settle_windows=0)


def test_a_run_resumed_from_its_states_settles_as_the_uninterrupted_one(loading_spec, rev_cache):
    """Two increments with settling at every step, straight on and through export_states: bitwise equal."""
    second = np.diag([1.0 + 8e-4, 1.0 - 2e-3])[None]
    with _loaded(loading_spec, rev_cache, settle_drift=1e-12) as material:
        states = material.export_states()
        committed_F = material.committed_F.copy()
        straight, _ = material.evaluate(second, tangent=False)
        assert material.stats.last.settled == 1
    settings = DemSettings(tangent="secant", settle_drift=1e-12)
    with DemMaterial(
        loading_spec, 1, settings, pool="inprocess", cache_dir=rev_cache, states=states, committed_F=committed_F
    ) as resumed:
        again, _ = resumed.evaluate(second, tangent=False)
        assert resumed.stats.last.settled == 1
    np.testing.assert_array_equal(straight, again)
