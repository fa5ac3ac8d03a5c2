"""Settling a drifting REV (coupling.DemMaterial's settle_drift): a committed state whose stress drifts at rest
by more than settle_drift x |P| is replaced by the end of its drift run before the step's trials start from it.

One Gauss point of a 64-disc REV that does not relax, on the in-process pool: loaded by one increment, it
drifts when run on at a fixed F (a dynamic state), so a tiny settle_drift settles it and a large one does not.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coupling import DemMaterial
from coupling.errors import CouplingSettingsError
from yade_rev import Rev, RevState


@pytest.fixture(scope="module")
def loading_spec(small_spec):
    return dataclasses.replace(small_spec, quasi_static=small_spec.quasi_static.loading_only())


def _loaded(spec, cache, settle_drift: float) -> DemMaterial:
    """The material after one committed compression increment (its at-rest trial not yet asked)."""
    material = DemMaterial(spec, 1, pool="inprocess", cache_dir=cache, tangent="secant", settle_drift=settle_drift)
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


def test_settle_drift_must_be_a_fraction(loading_spec, rev_cache):
    with pytest.raises(CouplingSettingsError, match=r"settle_drift must be finite and >= 0, got -0\.1"):
        DemMaterial(loading_spec, 1, pool="inprocess", cache_dir=rev_cache, settle_drift=-0.1)


def test_a_run_resumed_from_its_states_settles_as_the_uninterrupted_one(loading_spec, rev_cache):
    """Two increments with settling at every step, straight on and through export_states: bitwise equal."""
    second = np.diag([1.0 + 8e-4, 1.0 - 2e-3])[None]
    with _loaded(loading_spec, rev_cache, settle_drift=1e-12) as material:
        states = material.export_states()
        committed_F = material.committed_F.copy()
        straight, _ = material.evaluate(second, tangent=False)
        assert material.stats.last.settled == 1
    with DemMaterial(
        loading_spec, 1, pool="inprocess", cache_dir=rev_cache, tangent="secant", settle_drift=1e-12,
        states=states, committed_F=committed_F,
    ) as resumed:  # fmt: skip
        again, _ = resumed.evaluate(second, tangent=False)
        assert resumed.stats.last.settled == 1
    np.testing.assert_array_equal(straight, again)
