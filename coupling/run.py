"""The two-scale run: open (or resume) a run file, solve with fem's Newton, finish the file.

:func:`run_two_scale` is the three parts in order: :func:`open_run` makes the RunRecorder (a new run's
reference record, or a resumed run's records up to its checkpoint and fem's state there),
:func:`solve_run` runs fem's solve with the recorder as its ``on_step`` (one history row, progress line
and file rewrite per converged step, a checkpoint every few steps) and marks the file "stopped" or
"failed" when the solve raises, :func:`finish_run` writes the last checkpoint with status "complete".
The file's schema, writer and reader are in coupling.runfile.
"""

from __future__ import annotations

import contextlib
import json
import logging
import signal
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coupling.errors import CheckpointError, CouplingError, CouplingSettingsError, RunInterrupted
from coupling.recorder import STOP, Checkpointable, RunRecorder, history_row, reference_record, step_record
from coupling.runfile import RunData, material_fields, read_run
from fem import solver as fem_solver
from fem.errors import ConvergenceError
from fem.solver import SolverState
from yade_rev.state import RevState

log = logging.getLogger(__name__)
RUN_FILE = "run.h5"


@dataclass
class RunOutput:
    """What run_two_scale returns: the solve's result, the run's data and where it was written."""

    path: Path
    data: RunData
    result: object
    wall_time: float
    material_stats: dict


def open_run(problem, out_dir: Path, *, config: dict | None = None, resume: bool = False, checkpoint_every: int = 5):
    """A RunRecorder for ``out_dir/run.h5`` and the fem SolverState to start from (None: from the start).

    A new run starts with its reference record (F = I, the problem's initial stress); ``resume`` continues
    the file's checkpoint, refused (CheckpointError) when the file has none or another ``config``. The
    material (``problem.material``, a Checkpointable) must have been created from that checkpoint
    (:func:`material_arguments`).
    """
    if not isinstance(checkpoint_every, int) or checkpoint_every < 1:
        raise CouplingSettingsError(f"checkpoint_every must be a positive int, got {checkpoint_every!r}")
    material = problem.material
    if not isinstance(material, Checkpointable):
        raise CouplingSettingsError(f"the material {type(material).__name__} is not Checkpointable (a DemMaterial)")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / RUN_FILE
    config = dict(config or {})
    start = None
    if resume:
        data = _resumable(path, config)
        start = SolverState.from_arrays(data.checkpoint.solver)
        log.info("resuming %s from the checkpoint at step %d", path, data.checkpoint.step)
    else:
        data = _reference_data(problem, config)
    first = 0.0 if start is None else float(start.load_factor)
    return RunRecorder(path, data, material, checkpoint_every=checkpoint_every, first_load_factor=first), start


def _reference_data(problem, config: dict) -> RunData:
    """A new run's RunData: the mesh and the reference record (F = I, the initial stress everywhere)."""
    material, mesh = problem.material, problem.mesh
    data = RunData(config, np.asarray(mesh.nodes), np.asarray(mesh.elements), mesh.element_type)
    n_gp = material.n_gauss_points
    initial = np.asarray(problem.initial_stress if problem.initial_stress is not None else np.zeros((2, 2)))
    selective, selective_fields = step_record(material)  # the selective two-scale's columns (all points active)
    data.append(
        {**history_row(reference_record(initial), 0.0, None, [0] * len(material.stats.per_worker)), **selective},
        {},
        {
            "u": np.zeros_like(mesh.nodes, dtype=float),
            "F": np.tile(np.eye(2), (n_gp, 1, 1)),
            "P": np.tile(initial, (n_gp, 1, 1)),
            "cauchy": np.tile(initial, (n_gp, 1, 1)),
            **material_fields(material),
            **selective_fields,
        },
    )
    return data


def _resumable(path: Path, config: dict) -> RunData:
    """The run file's data up to its checkpoint, checked against ``config``."""
    if not path.is_file():
        raise CheckpointError(f"{path}: no run file to resume from")
    data = read_run(path)
    if data.checkpoint is None:
        raise CheckpointError(f"{path}: the run has no checkpoint to resume from")
    if data.config != json.loads(json.dumps(config, sort_keys=True)):
        raise CheckpointError(f"{path}: the run was made with another configuration; cannot resume it")
    data.truncate(data.checkpoint.step + 1)
    data.status, data.message = "running", ""
    return data


@contextlib.contextmanager
def stop_on_signals():
    """While inside: SIGINT and SIGTERM ask the run to stop after its current step (saved with a
    checkpoint; RunInterrupted is raised then); a second SIGINT interrupts at once. Main thread only."""

    def request(signum, frame):
        if STOP.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        # Set before the line is written: a second Ctrl-C sent on reading it finds the stop requested.
        STOP.set()
        log.warning("%s: stopping after the current step (again to stop at once)", signal.Signals(signum).name)

    previous = {sig: signal.signal(sig, request) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        STOP.clear()


def solve_run(recorder: RunRecorder, problem, stepping, newton, start=None):
    """fem's solve from ``start``, recorded by ``recorder``; returns fem's SolveResult.

    A ConvergenceError leaves the file "stopped" (the converged steps are valid results) with a checkpoint
    at the last converged step (where an examination of the stuck step starts), any other exception "failed" with
    the last periodic checkpoint; both are re-raised.
    """
    try:
        return fem_solver.solve(problem, stepping, newton, start=start, on_step=recorder.on_step)
    except RunInterrupted as error:
        recorder.close("interrupted", str(error))
        raise
    except ConvergenceError as error:
        # The material is back at its committed states (the failed attempt was reverted): those of last_state.
        last = error.last_state if error.last_state is not None and error.last_state.step > 0 else None
        try:
            recorder.close("stopped", str(error), solver_state=last)
        except CouplingError as broken:  # the workers cannot give their states: keep the periodic checkpoint
            log.warning("no checkpoint at the last converged step (%s)", broken)
            recorder.close("stopped", str(error))
        raise
    except BaseException as error:
        recorder.close("failed", f"{type(error).__name__}: {error}")
        raise


def finish_run(recorder: RunRecorder, result) -> RunOutput:
    """Checkpoint the final state, mark the file "complete", log the run's cost; returns a RunOutput."""
    recorder.close("complete", solver_state=result.state)
    wall_time = recorder.elapsed
    stats = recorder.material.stats.as_dict()
    total, n_workers = stats["total"], max(len(stats["per_worker"]), 1)
    log.info(
        "run complete: %d steps, %.1f s, %d REV runs (%d shared), %d DEM steps, workers %.0f %% of the time in YADE",
        recorder.data.n_records - 1,
        wall_time,
        total["runs"],
        total["saved_runs"],
        total["dem_steps"],
        100.0 * total["step_time"] / max(wall_time * n_workers, 1e-300),
    )
    return RunOutput(recorder.path, recorder.data, result, wall_time, stats)


def run_two_scale(
    problem,
    stepping,
    newton,
    out_dir: Path,
    *,
    checkpoint_every: int = 5,
    resume: bool = False,
    config: dict | None = None,
) -> RunOutput:
    """Solve ``problem`` (whose material is a DemMaterial) and write ``out_dir/run.h5``.

    One progress line per converged step goes to the ``coupling.run`` logger (step, load factor,
    Newton iterations and residuals, REV runs, wall time, estimated time left); the same figures
    go to the history, written (atomically) after every converged step. Every ``checkpoint_every``
    steps and at the end, the solver state and every Gauss point's committed REV state become the
    file's checkpoint (the last one is rewritten with the history until the next). With ``resume``,
    the run continues from the file's checkpoint; the material must have been created from it
    (``DemMaterial(..., states=..., committed_F=...)``, see :func:`material_arguments`).
    Returns a RunOutput; a solve that fails writes status "stopped" or "failed" with the last
    checkpoint and re-raises.
    """
    recorder, start = open_run(problem, out_dir, config=config, resume=resume, checkpoint_every=checkpoint_every)
    result = solve_run(recorder, problem, stepping, newton, start)
    return finish_run(recorder, result)


def material_arguments(path: Path, *, trust: bool = False) -> dict:
    """Keyword arguments that recreate a DemMaterial at the checkpoint of ``path`` (for resuming). Every
    state is checked here first (yade_rev.RevState.from_bytes: damage, and a signature of another user
    unless ``trust``), so a foreign checkpoint is refused before any worker starts."""
    checkpoint = read_run(Path(path)).checkpoint
    if checkpoint is None:
        raise CheckpointError(f"{path}: the run has no checkpoint to resume from")
    for key, blob in checkpoint.states.items():
        RevState.from_bytes(blob, source=f"{path} checkpoint state {key}", trust=trust)
    return {
        "states": (checkpoint.keys, checkpoint.states),
        "committed_F": checkpoint.committed_F,
        "tangent_memory": checkpoint.material,
        "trust_states": trust,
    }
