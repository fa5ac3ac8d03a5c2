"""What a two-scale run records at each converged step: the history row, the progress line, the checkpoint.

The recorder sees the material only through :class:`Checkpointable`, so any material that offers those
few members (a DemMaterial on any pool: in-process, worker processes, MPI ranks, a pool that replaces
dead workers) is recorded and checkpointed the same way.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import signal
import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Protocol, runtime_checkable

import numpy as np

from coupling.errors import RunInterrupted
from coupling.faults import injected_fault
from coupling.protocol import CallStats
from coupling.runfile import Checkpoint, RunData, material_fields, write_run

# Progress lines are the run's log: one logger for the whole run (coupling.run), wherever they are made.
log = logging.getLogger("coupling.run")

#: Set (by coupling.run.stop_on_signals) to stop a run after its current step, saved with a checkpoint.
STOP = threading.Event()


#: The step after which the driver kills itself ("driver:kill@N", coupling.faults), read once when it starts.
_DRIVER = injected_fault("driver")
DRIVER_FAULT = _DRIVER[1] if _DRIVER is not None and _DRIVER[0] == "kill" else None


@runtime_checkable
class Checkpointable(Protocol):
    """What a material offers to be recorded and checkpointed by a RunRecorder.

    n_gauss_points: number of Gauss points; committed_F: (n_gp, 2, 2) F of each committed state;
    void_ratio: (n_gp,) void ratio of each committed state (a material with ``micro``, (n_gp,) records of
    yade_rev.micro, records all the micro fields instead: coupling.runfile.material_fields); stats: cumulative
    cost with ``total`` (a CallStats) and ``per_worker`` (one CallStats per worker, their number fixed for the run);
    export_states(): each point's committed state key and every distinct committed state's bytes;
    tangent_memory(): what else the material carries from one step to the next, as named arrays.
    """

    n_gauss_points: int
    committed_F: np.ndarray
    void_ratio: np.ndarray

    @property
    def stats(self): ...

    def export_states(self) -> tuple[dict[int, str], dict[str, bytes]]: ...

    def tangent_memory(self) -> dict[str, np.ndarray]: ...


def reference_record(initial_stress: np.ndarray) -> SimpleNamespace:
    """The reference state (row 0) as a record like fem's StepRecord: step 0, no iteration, no residual,
    the mean Cauchy stress of the initial stress (2, 2) (at F = I, P and sigma coincide)."""
    return SimpleNamespace(
        step=0,
        load_factor=0.0,
        iterations=0,
        residuals=[],
        energies=[],
        cuts=0,
        noise_floor=False,
        floor=np.nan,
        floor_converged=False,
        mean_cauchy=np.asarray(initial_stress, dtype=float),
    )


def history_row(record, wall: float, delta: CallStats | None, worker_runs: list[int]) -> dict:
    """One history row (coupling.runfile schema) from fem's StepRecord (or :func:`reference_record`),
    the step's wall time, its REV cost ``delta`` (None: no run) and its runs per worker."""
    residuals, energies = list(record.residuals), list(getattr(record, "energies", []) or [np.nan])
    return {
        "step": int(record.step),
        "load_factor": float(record.load_factor),
        "iterations": int(record.iterations),
        "residual": float(getattr(record, "residual", residuals[-1] if residuals else np.nan)),
        "energy": float(energies[-1]),
        "wall_time": float(wall),
        "rev_runs": 0 if delta is None else int(delta.runs),
        "saved_runs": 0 if delta is None else int(delta.saved_runs),
        "dem_steps": 0 if delta is None else int(delta.dem_steps),
        "yade_time": 0.0 if delta is None else float(delta.step_time),
        "switch_time": 0.0 if delta is None else float(delta.restore_time + delta.save_time),
        "cuts": int(getattr(record, "cuts", 0)),
        "settled": 0 if delta is None else int(delta.settled),
        "noise_floor": bool(getattr(record, "noise_floor", False)),
        "residual_floor": float(getattr(record, "floor", np.nan)),
        "floor_converged": bool(getattr(record, "floor_converged", False)),
        "stabilising": float(getattr(record, "stabilising", 0.0)),
        "stabilising_work": float(getattr(record, "stabilising_work", 0.0)),
        "work": float(getattr(record, "work", 0.0)),
        "mean_cauchy": np.asarray(record.mean_cauchy, dtype=float),
        "worker_runs": np.asarray(worker_runs, dtype=np.int64),
    }


@dataclasses.dataclass(frozen=True)
class Progress:
    """What a progress callback (RunRecorder.progress) is given after each converged step, once it is saved:
    the step, its load factor in [0, 1], its Newton iterations, the run's wall time so far and the
    estimated time left (s; 0 at the end)."""

    step: int
    load_factor: float
    iterations: int
    elapsed: float
    remaining: float


def step_record(material) -> tuple[dict, dict]:
    """The material's own history columns and Gauss-point fields of its last committed step (a DemMaterial's
    ``step_record()``: the selective two-scale's, coupling.selective), empty for a material without them."""
    record = getattr(material, "step_record", None)
    return record() if callable(record) else ({}, {})


def format_duration(seconds: float) -> str:
    """A short human duration: 9s, 4m05s, 2h07m; "?" when unknown."""
    if not np.isfinite(seconds):
        return "?"
    minutes, secs = divmod(round(float(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else (f"{minutes}m{secs:02d}s" if minutes else f"{secs}s")


class RunRecorder:
    """Records a run into ``path`` (a run.h5): fem's ``on_step`` callback, and the final states.

    data: the RunData to extend (a new run's reference record, or a resumed run's records up to its
    checkpoint); material: the Checkpointable being solved; checkpoint_every: steps between checkpoints
    (and at load factor 1); first_load_factor: the load factor the solve starts from (for the ETA).
    progress: called with a :class:`Progress` after every saved step (None: none).
    """

    progress = None

    def __init__(
        self,
        path: Path,
        data: RunData,
        material: Checkpointable,
        *,
        checkpoint_every: int = 5,
        first_load_factor: float = 0.0,
    ):
        self.path, self.data, self.material = Path(path), data, material
        self.checkpoint_every = checkpoint_every
        self.first_load_factor = float(first_load_factor)
        self.started = self._step_started = time.perf_counter()
        self._previous = dataclasses.replace(material.stats.total)
        self._previous_workers = [dataclasses.replace(w) for w in material.stats.per_worker]

    @property
    def elapsed(self) -> float:
        """Seconds since the recorder was made (the solve's wall time so far)."""
        return time.perf_counter() - self.started

    def on_step(self, record, fields) -> None:
        """fem's on_step: append the step's record and fields, log its progress line, checkpoint when due,
        and rewrite the run file (so a killed run keeps every converged step; a resume restarts from the
        last checkpoint and recomputes the steps after it identically)."""
        now = time.perf_counter()
        wall, self._step_started = now - self._step_started, now
        delta, worker_runs = self._cost_since_last()
        selective, selective_fields = step_record(self.material)
        self.data.append(
            {**history_row(record, wall, delta, worker_runs), **selective},
            record.boundary_forces,
            {
                "u": fields.displacement,
                "F": fields.F,
                "P": fields.P,
                "cauchy": fields.cauchy,
                **material_fields(self.material),
                **selective_fields,
            },
        )
        eta = self._log_progress(record, delta, worker_runs, wall, now, selective)
        stopping = STOP.is_set()
        # Step 1 too: a run interrupted early has something to resume from.
        if (
            record.step % self.checkpoint_every == 0
            or record.step == 1
            or record.load_factor >= 1.0 - 1e-12
            or stopping
        ):
            self.checkpoint(record.step, fields.state)
        write_run(self.path, self.data)
        if DRIVER_FAULT is not None and record.step == DRIVER_FAULT:
            os.kill(os.getpid(), signal.SIGKILL)  # tests: the driver killed right after a step is saved
        if self.progress is not None:
            self.progress(
                Progress(int(record.step), float(record.load_factor), int(record.iterations), now - self.started, eta)
            )
        if stopping:
            raise RunInterrupted(record.step)

    def _cost_since_last(self) -> tuple[CallStats, list[int]]:
        stats = self.material.stats
        delta = dataclasses.replace(stats.total)
        for name in delta.__dataclass_fields__:
            setattr(delta, name, getattr(stats.total, name) - getattr(self._previous, name))
        worker_runs = [w.runs - p.runs for w, p in zip(stats.per_worker, self._previous_workers, strict=True)]
        self._previous = dataclasses.replace(stats.total)
        self._previous_workers = [dataclasses.replace(w) for w in stats.per_worker]
        return delta, worker_runs

    def _log_progress(
        self, record, delta: CallStats, worker_runs: list[int], wall: float, now: float, selective=None
    ) -> float:
        """Log the step's progress line; returns the estimated time left (s)."""
        remaining = (1.0 - record.load_factor) / max(record.load_factor - self.first_load_factor, 1e-300)
        eta = (now - self.started) * remaining if record.load_factor < 1.0 else 0.0
        floor = getattr(record, "floor", 0.0)
        # The floor only when the REVs measured one (they do when they relax: yade_rev.relaxation).
        notes = [f"floor {floor:.1e}"] if floor > 0 else []
        if getattr(record, "floor_converged", False):
            notes.append("at the measured floor")
        if getattr(record, "noise_floor", False):
            notes.append("best iterate kept")
        if getattr(record, "stabilising", 0.0):
            notes.append(f"stabilised, force {record.stabilising:.1e}")
        if delta.settled:
            notes.append(f"{delta.settled} settled")
        if selective:  # coupling.selective: the points whose REV ran as active ones, and the verified ones
            notes.append(f"active {selective['active_points']}/{self.material.n_gauss_points}")
            notes.append(f"verified {selective['verified_points']} (error {selective['verify_error']:.1e})")
        log.info(
            "step %d  load %.4f  Newton %d (residuals %s%s)  REV runs %d (+%d shared)  split %s  %.1f s  ETA %s",
            record.step,
            record.load_factor,
            record.iterations,
            " ".join(f"{r:.1e}" for r in record.residuals),
            "".join(f"; {note}" for note in notes),
            delta.runs,
            delta.saved_runs,
            "/".join(str(r) for r in worker_runs),
            wall,
            format_duration(eta),
        )
        return eta

    def checkpoint(self, step: int, solver_state) -> Checkpoint:
        """Make fem's ``solver_state`` and the material's committed states the run's checkpoint."""
        keys, states = self.material.export_states()
        self.data.checkpoint = Checkpoint(
            step=int(step),
            solver=solver_state.to_arrays(),
            keys=keys,
            states=states,
            committed_F=np.array(self.material.committed_F, dtype=float),
            material=self.material.tangent_memory(),
        )
        return self.data.checkpoint

    def close(self, status: str, message: str = "", solver_state=None) -> None:
        """Write the run file with its final ``status`` (and a last checkpoint at ``solver_state``)."""
        if solver_state is not None:
            self.checkpoint(solver_state.step, solver_state)
        self.data.status, self.data.message = status, message
        write_run(self.path, self.data)
