"""The drift of a committed REV state at rest, and settling a state that collapses by itself.

Without relaxation a committed state is a moving one: any increment, however small, runs at least
``min_steps``, over which its stress drifts whatever the increment. That drift is the scale below which
Newton's corrections cannot balance the stress (``drift_floor`` reports it as each trial's stress noise);
and a state drifting by more than ``settle_drift`` x its largest |P| entry is settled: replaced by the end
of its drift run, having run on at a fixed F, so that the step's trials start from a state that has done
part of its collapse instead of Newton trying to balance a stress that moves by itself.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from coupling.keys import state_key
from coupling.protocol import CallStats
from yade_rev import pending as pending_runs

log = logging.getLogger(__name__)


def rest_steps(rev) -> int:
    """The DEM steps of a run at dF = 0 (min_steps): a drift window, and a zero increment's offsets."""
    return rev.spec.quasi_static.n_steps(np.eye(2))


class Settling:
    """The drift and settling policy of one Gauss-point store's committed states.

    ``states`` (key -> state) and ``readings`` (key -> (micro measures, stress noise (2, 2))) are the store's
    own tables, shared: a settled state and its reading are written there. ``rev_for(state)`` is the REV
    handle of a state, ``account(result, stats)`` counts a run in a reply's statistics.
    """

    def __init__(self, states: dict, readings: dict, rev_for: Callable, account: Callable):
        self._states = states
        self._readings = readings
        self._rev_for = rev_for
        self._account = account
        self.drift_floor = False
        self.settle_drift = 0.0
        self.settle_windows = 1
        self._drift: dict[str, np.ndarray] = {}  # a committed state's drift (see drift), once measured
        self._drift_end: dict[str, tuple[object, np.void, np.ndarray]] = {}  # its run's end, micro measures, P (settle)
        self._settled_keys: set[str] = set()  # committed states made by settling: not settled again

    def configure(self, drift_floor: bool, settle_drift: float, settle_windows: int) -> None:
        """The policy a Setup asks for."""
        self.drift_floor = bool(drift_floor)
        self.settle_drift = float(settle_drift)
        self.settle_windows = int(settle_windows)

    def noise(self, committed_key: str, rev, stats: CallStats) -> np.ndarray | None:
        """With drift_floor and a spec that does not relax, the stress noise of every trial from the committed
        state: its drift; None otherwise (a trial's noise is then its own run's)."""
        if not self.drift_floor or rev.spec.quasi_static.relaxes:
            return None
        return self.drift(committed_key, stats)

    def drift(self, committed_key: str, stats: CallStats) -> np.ndarray:
        """|P - P_committed| (2, 2) after the committed state merely ran on for ``min_steps`` at dF = 0.

        At a collapsing point it reaches 11 % of |P|. One run of min_steps per committed state, measured
        when first asked; a settled state's is the drift of its last settling window (settle), which ended at it.
        """
        if committed_key not in self._drift:
            committed = self._states[committed_key]
            rev = self._rev_for(committed)
            n_steps = rest_steps(rev)
            if self.settle_drift > 0 and committed_key not in self._settled_keys:
                # Its end may become the committed state (settle): left unsaved until then.
                result, end = pending_runs.advance(rev, committed, np.zeros((2, 2)), n_steps=n_steps)
                self._drift_end[committed_key] = (end, rev.micro(), result.P)
            else:
                result, _ = rev.advance(committed, np.zeros((2, 2)), keep_state=False, n_steps=n_steps)
            self._account(result, stats)
            self._drift[committed_key] = np.abs(result.P - np.asarray(committed.P))
        return self._drift[committed_key]

    def settle(self, gp: int, committed_key: str, stats: CallStats) -> str:
        """``gp``'s committed key, after settling it when its state collapses by itself.

        With ``settle_drift`` > 0 (a spec without relaxation), a committed state whose drift at rest (see drift)
        exceeds settle_drift x its largest |P| entry is replaced by the end of that drift run. Once per
        committed state and step: a cut step's retries start from the settled state as it is. With
        settle_windows > 1 it runs on for more windows of min_steps while the last one still drifted by more
        than that (a collapse slower than one window), and the settling is adopted only when the second window
        still drifted by more: a drift that dies out within the first window is the loading's own transient
        (every REV right after an increment: 1 % of |P| over the first 100 steps, 0.01 % over the next, at
        100 and at 400 discs), not a collapse, and the committed state stays as it is.
        """
        if self.settle_drift <= 0 or committed_key in self._settled_keys:
            return committed_key
        committed = self._states[committed_key]
        if self._rev_for(committed).spec.quasi_static.relaxes:
            return committed_key
        drift = self.drift(committed_key, stats)
        drift_end = self._drift_end.pop(committed_key, None)  # its live scene is free again unless settling
        threshold = self.settle_drift * np.abs(np.asarray(committed.P)).max()
        if drift.max() <= threshold:
            return committed_key
        # Over several windows the threshold decides where the settling ends: both belong to its key.
        how = "settled" if self.settle_windows == 1 else f"settled {self.settle_windows} {self.settle_drift!r}"
        settled_key = state_key(committed_key, how)
        if settled_key not in self._states:
            saved, measured, windows, last_drift = self._run_on(*drift_end, drift, threshold, stats)
            if self.settle_windows > 1 and windows == 2 and last_drift.max() <= threshold:
                # The loading's own transient, spent within the first window: the state is not collapsing,
                # and adopting the run would be a relaxation after the increment.
                log.debug("gp %d: drift %.2e then %.2e, a transient: not settled", gp, drift.max(), last_drift.max())
                self._settled_keys.add(committed_key)
                return committed_key
            self._states[settled_key] = saved
            # Its drift is that of the window that ended at it, already run: a drift run of its own would cost
            # one more run per settled point and step, a sixth of a step's runs before the peak.
            self._readings[settled_key] = (measured, last_drift)
            self._drift[settled_key] = last_drift
            stats.settled += 1
            log.info(
                "gp %d settled over %d window(s) (drift %.2e, then %.2e)", gp, windows, drift.max(), last_drift.max()
            )
        self._settled_keys.add(settled_key)
        return settled_key

    def _run_on(self, end, measured, P: np.ndarray, drift: np.ndarray, threshold: float, stats: CallStats):
        """The drift run's ``end`` (its micro measures, yade_rev.micro, and its P) run on at rest for up to
        settle_windows - 1 more windows of min_steps while the window before drifted by more than ``threshold``
        (|P| units), saved once at the end (yade_rev.pending.run_on); returns the end's RevState, its micro
        measures, the windows run in all (the drift run that made ``end`` is the first) and the last window's
        drift (2, 2)."""
        rev = self._rev_for(end)
        previous_P, last_drift = np.asarray(P), drift

        def drifts_on(result) -> bool:
            nonlocal previous_P, last_drift
            last_drift, previous_P = np.abs(result.P - previous_P), result.P
            return bool(last_drift.max() > threshold)

        saved, windows, reruns, switch_time = pending_runs.run_on(
            rev, end, n_steps=rest_steps(rev), go_on=drifts_on, max_windows=self.settle_windows - 1
        )
        for result in (*reruns, *windows):
            self._account(result, stats)
        stats.restore_time += switch_time  # its one switch and one save: state switching, as the runs' restores
        if windows:
            measured = rev.micro()
        return saved, measured, 1 + len(windows), last_drift

    def new_step(self) -> None:
        """A step was committed: a state settled in it may settle again, as it would after a resume (which
        starts with no memory of settling), so that restarts stay bitwise."""
        self._settled_keys.clear()

    def forget(self, alive: set[str]) -> None:
        """Drop what is known of every state but the ``alive`` keys."""
        for cache in (self._drift, self._drift_end):
            for key in [key for key in cache if key not in alive]:
                del cache[key]
        self._settled_keys &= alive
