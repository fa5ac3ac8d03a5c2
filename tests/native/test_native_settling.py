"""A settling's windows on the native engine (yade_rev.pending.run_on, whose states are always saved): the
windows ``advance`` makes one after the other, stopped where the caller says."""

from __future__ import annotations

import numpy as np

from yade_rev import pending


def test_run_on_a_native_rev_is_advance_window_after_window(native100):
    rev = native100
    start = rev.advance(rev.reference, np.array([[3e-4, 0.0], [0.0, -1e-3]]), keep_state=True)[1]
    expected, state = [], start
    for _ in range(2):
        result, state = rev.advance(state, np.zeros((2, 2)), keep_state=True, n_steps=5)
        expected.append(result.P)
    seen = []
    end, windows, reruns, _ = pending.run_on(
        rev, start, n_steps=5, go_on=lambda result: seen.append(result) or len(seen) < 2, max_windows=4
    )
    assert len(windows) == 2 and reruns == []
    for window, P in zip(windows, expected, strict=True):
        np.testing.assert_array_equal(window.P, P)
    np.testing.assert_array_equal(end.P, expected[-1])
