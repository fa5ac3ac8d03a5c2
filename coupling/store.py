"""The worker side: the REV states of the Gauss points one worker owns, and the runs on them.

States are addressed by key, not by Gauss point: a key names a state by its history (the
sample it started from and every increment committed since), so points whose keys are equal
hold bitwise-identical states (YADE is deterministic with one thread when every run starts from
a restored state). Points sharing a key and an increment are computed once (dedupe), and a trial
evaluated again within a step (a repeated Newton iterate, a line search) is not run again.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from coupling.errors import ProtocolError
from coupling.keys import state_key
from coupling.protocol import (
    CallStats,
    Evaluate,
    EvaluateReply,
    Setup,
    StatesReply,
    check_version,
)
from coupling.settling import Settling, rest_steps
from yade_rev import RevSpec, RevState, make_rev, micro, set_threads
from yade_rev import pending as pending_runs

log = logging.getLogger(__name__)


@dataclass
class _Trial:
    """What is known of one trial (committed state + increment) within the current step."""

    key: str
    stress: np.ndarray
    n_steps: int
    micro: np.void  # the run's end's micro measures (yade_rev.micro)
    noise: np.ndarray  # (2, 2) the stress noise of the main run (yade_rev.relaxation)
    perturbed: dict[bytes, np.ndarray] = field(default_factory=dict)
    stiffness: np.ndarray | None = None


class GaussPointStore:
    """Committed and trial REV states of a set of Gauss points, living in one process."""

    def __init__(self, worker: int = 0):
        self.worker = worker
        self._revs: dict[str, object] = {}
        self._states: dict[str, object] = {}
        self._committed: dict[int, str] = {}
        self._trial_of: dict[int, str] = {}
        self._trials: dict[str, _Trial] = {}
        # A committed state's micro measures (yade_rev.micro) and stress noise (2, 2), known when a run of this
        # store produced it (for the trials of a zero increment, which run nothing).
        self._committed_reading: dict[str, tuple[np.void, np.ndarray]] = {}
        self.settling = Settling(self._states, self._committed_reading, self._rev_for, self._account)
        self._at_commit = CallStats()  # the saves (or runs) that commit made, reported by the next call

    # -- set-up ---------------------------------------------------------------------------------
    def setup(self, message: Setup) -> None:
        """Create (or, when resuming, load) the committed state of every owned Gauss point."""
        check_version(message)
        set_threads(message.threads)
        self.settling.configure(message.drift_floor, message.settle_drift, message.settle_windows)
        # With settling, a drift run's end waits unsaved too (Settling.settle) beside each point's pending trial.
        pending_runs.reserve(len(message.gauss_points) * (2 if self.settling.settle_drift > 0 else 1))
        spec = RevSpec.from_dict(message.spec)
        seeds = message.seeds if message.seeds is not None else (spec.seed,) * len(message.gauss_points)
        if len(seeds) != len(message.gauss_points):
            raise ProtocolError(f"{len(seeds)} seeds for {len(message.gauss_points)} Gauss points")
        # One Rev handle per distinct sample; it prepares (or loads) its sample only when asked.
        revs = [
            self._rev(spec if seed == spec.seed else dataclasses.replace(spec, seed=seed), message.cache_dir)
            for seed in seeds
        ]
        if message.keys is not None:
            if message.states is None:
                raise ProtocolError("Setup with committed keys needs the state bytes too")
            missing = sorted({message.keys[gp] for gp in message.gauss_points} - set(message.states))
            if missing:
                raise ProtocolError(f"Setup names states it does not carry: {missing[:3]}")
            for key, blob in message.states.items():
                self._states[key] = RevState.from_bytes(blob, trust=message.trust)
            for gp in message.gauss_points:
                self._committed[gp] = message.keys[gp]
            self._load_references()
            return
        for gp, rev in zip(message.gauss_points, revs, strict=True):
            key = state_key("reference", rev.spec.key())
            self._states.setdefault(key, rev.reference)
            self._committed[gp] = key

    def _load_references(self) -> None:
        """Resuming: each sample's reference from its cache entry, the orientations its discs' rotations are
        measured from (yade_rev.micro); without an entry they read NaN rather than prepare the sample again."""
        for rev in self._revs.values():
            if rev.cache_path.is_file():
                _ = rev.reference
            else:
                log.warning("no cached reference %s: the mean rotation of its points reads NaN", rev.cache_path)

    def _rev(self, spec, cache_dir=None):
        key = spec.key()
        if key not in self._revs:
            self._revs[key] = make_rev(spec, cache_dir=cache_dir)  # Rev, or NativeRev for engine "native"
        return self._revs[key]

    def _rev_for(self, state):
        try:
            return self._revs[state.spec_key]
        except KeyError:
            raise ProtocolError(
                f"worker {self.worker} holds a state of sample {state.spec_key}, which no Setup described"
            ) from None

    # -- trials ---------------------------------------------------------------------------------
    def evaluate(self, message: Evaluate) -> EvaluateReply:
        """Run the main increment (and the offset runs) of each requested Gauss point."""
        check_version(message)
        started = time.perf_counter()
        stats, self._at_commit = self._at_commit, CallStats()
        n_points, n_offsets = len(message.gauss_points), len(message.offsets)
        if message.increments.shape != (n_points, 2, 2):
            raise ProtocolError(f"increments have shape {message.increments.shape}, expected ({n_points}, 2, 2)")
        stress = np.empty((n_points, 2, 2))
        perturbed = np.empty((n_points, n_offsets, 2, 2))
        stiffness = np.empty((n_points, 2, 2, 2, 2)) if message.stiffness else None
        micro_records = micro.absent(n_points)
        noise = np.empty((n_points, 2, 2))
        for row, (gp, increment) in enumerate(zip(message.gauss_points, message.increments, strict=True)):
            committed_key = self._committed_key(gp)
            if message.settle:
                committed_key = self._committed[gp] = self.settling.settle(gp, committed_key, stats)
            increment = np.ascontiguousarray(increment, dtype=float) + 0.0  # canonical zero
            owner = b"" if message.dedupe else f"gp{gp}".encode()
            trial_key = state_key(committed_key, increment.tobytes(), owner)
            trial = self._trials.get(trial_key)
            if trial is None and not np.any(increment):
                trial = self._at_rest(committed_key, trial_key, stats)
            elif trial is None:
                trial = self._main_run(committed_key, trial_key, increment, stats)
            else:
                stats.saved_runs += 1
            for column, offset in enumerate(message.offsets):
                offset_key = np.ascontiguousarray(offset, dtype=float).tobytes()
                if offset_key not in trial.perturbed:
                    trial.perturbed[offset_key] = self._offset_run(committed_key, trial, increment + offset, stats)
                else:
                    stats.saved_runs += 1
                perturbed[row, column] = trial.perturbed[offset_key]
            if message.stiffness:
                if trial.stiffness is None:
                    trial.stiffness = self._stiffness(trial, stats)
                stiffness[row] = trial.stiffness
            stress[row] = trial.stress
            micro_records[row] = trial.micro
            noise[row] = trial.noise
            self._trial_of[gp] = trial_key
        stats.wall_time = time.perf_counter() - started
        return EvaluateReply(self.worker, stress, perturbed, stiffness, micro_records, stats, noise)

    def _committed_key(self, gp: int) -> str:
        try:
            return self._committed[gp]
        except KeyError:
            raise ProtocolError(
                f"worker {self.worker} does not own Gauss point {gp} (owns {sorted(self._committed)[:8]}...)"
            ) from None

    def _account(self, result, stats: CallStats) -> None:
        stats.runs += 1
        stats.dem_steps += result.dem_steps
        stats.relax_steps += result.relax_steps
        stats.step_time += result.step_time
        stats.restore_time += result.restore_time
        stats.save_time += result.save_time

    def _main_run(self, committed_key: str, trial_key: str, increment: np.ndarray, stats: CallStats) -> _Trial:
        committed = self._states[committed_key]
        rev = self._rev_for(committed)
        drift = self.settling.noise(committed_key, rev, stats)
        # Saved only if it is kept (yade_rev.pending): one trial a point and step is.
        result, state = pending_runs.advance(rev, committed, increment)
        self._account(result, stats)
        self._states[trial_key] = state
        # dem_steps counts the n loading steps plus the one that completes the deferred velGrad.
        noise = result.stress_noise if drift is None else drift
        # Measured while the run's end is live (no restore): 2-3 ms at 100 discs, docs/user-guide/outputs.md.
        trial = _Trial(trial_key, result.P, result.dem_steps - 1, rev.micro(), noise)
        self._trials[trial_key] = trial
        return trial

    def _at_rest(self, committed_key: str, trial_key: str, stats: CallStats) -> _Trial:
        """The trial of a zero increment: the committed state itself, its stress the state's own P, no run.

        A zero-increment run would only add relaxation steps (measured: the stress still drifts by ~1e-3
        sigma0 after the default relaxation), so the FEM's committed state would not be
        in balance at its own committed displacement; it cost one run per distinct point and step (the
        tangent predictor's first iterate). Offsets from here run as many loading steps as a zero increment.
        """
        committed = self._states[committed_key]
        rev = self._rev_for(committed)
        reading = self._committed_reading.get(committed_key)
        if reading is None:  # a state of the set-up, a checkpoint or a replaced worker: read it once
            started = time.perf_counter()
            rev.restore(committed)
            stats.restore_time += time.perf_counter() - started
            # Its relaxation's noise is not in the state: unknown, 0 (no floor is claimed for it).
            reading = self._committed_reading[committed_key] = (rev.micro(), np.zeros((2, 2)))
        measured, noise = reading
        drift = self.settling.noise(committed_key, rev, stats)
        noise = noise if drift is None else drift
        stats.saved_runs += 1
        n_steps = rest_steps(rev)
        trial = _Trial(committed_key, np.array(committed.P), n_steps, measured, noise)
        self._trials[trial_key] = trial
        return trial

    def _offset_run(self, committed_key: str, trial: _Trial, increment: np.ndarray, stats: CallStats) -> np.ndarray:
        committed = self._states[committed_key]
        rev = self._rev_for(committed)
        # Same number of loading steps as the main run: the difference measures the material,
        # not a change of loading rate.
        result, _ = rev.advance(committed, increment, keep_state=False, n_steps=trial.n_steps)
        self._account(result, stats)
        return result.P

    def _stiffness(self, trial: _Trial, stats: CallStats) -> np.ndarray:
        """The affine stiffness of the trial's state (a switch of scene when it is still live, yade_rev.live)."""
        state = self._kept(trial.key, stats)
        rev = self._rev_for(state)
        started = time.perf_counter()
        rev.restore(state)
        stats.restore_time += time.perf_counter() - started
        return rev.affine_stiffness()

    # -- step control ---------------------------------------------------------------------------
    def commit(self) -> None:
        """Each evaluated point's last trial becomes its committed state."""
        for gp, trial_key in self._trial_of.items():
            trial = self._trials[trial_key]  # its key is the committed one for a zero increment
            self._kept(trial.key, self._at_commit)
            self._committed[gp] = trial.key
            self._committed_reading[trial.key] = (trial.micro, trial.noise)
        self._forget_trials()
        # A state settled this step and committed again by a zero increment may settle again next step.
        self.settling.new_step()

    def _kept(self, key: str, stats: CallStats):
        """The RevState under ``key``, saved now (or its run made again) if it was still pending."""
        saved = self._states[key] = self._kept_state(self._states[key], stats)
        return saved

    def _kept_state(self, state, stats: CallStats):
        """``state`` as a RevState: saved now (or its run made again) if it is a pending one."""
        saved, rerun, save_time = pending_runs.keep(self._rev_for(state), state)
        if rerun is not None:
            self._account(rerun, stats)
        stats.save_time += save_time
        return saved

    def revert(self) -> None:
        """Drop every trial; committed states stay as they were."""
        self._forget_trials()

    def _forget_trials(self) -> None:
        self._trial_of.clear()
        self._trials.clear()
        alive = set(self._committed.values())
        for key in [key for key in self._states if key not in alive]:
            del self._states[key]
        for key in [key for key in self._committed_reading if key not in alive]:
            del self._committed_reading[key]
        self.settling.forget(alive)

    def export_states(self) -> StatesReply:
        """The committed key of every owned point and each committed state's bytes, once."""
        keys = dict(self._committed)
        states = {key: self._states[key].to_bytes() for key in sorted(set(keys.values()))}
        return StatesReply(self.worker, keys, states)

    @property
    def n_states(self) -> int:
        """REV states held in memory (committed and trial)."""
        return len(self._states)
