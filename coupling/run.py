"""The two-scale run: fem's Newton solve with a DemMaterial, progress lines, history, checkpoints.

Everything a run produces goes to one HDF5 file, ``run.h5``, rewritten atomically (a temporary
file, then a rename) after every converged step and at the end:

- attributes ``config`` (JSON), ``format``, ``status`` ("running", "complete", "stopped": the solver could
  not converge a step, the steps before it stand, or "failed": an error), ``message``;
- ``mesh/``: ``nodes`` (n_nodes, 2), ``elements`` (n_elements, n_per_element), attribute ``element_type``;
- ``history/``: one row per converged step (row 0 is the reference state): ``step``, ``load_factor``,
  ``iterations``, ``residual``, ``energy``, ``wall_time``, ``rev_runs``, ``saved_runs``, ``dem_steps``,
  ``yade_time``, ``switch_time``, ``cuts``, ``noise_floor`` (accepted at its best iterate, see
  fem.NewtonSettings.acceptable_residual), ``mean_cauchy`` (n, 2, 2), ``worker_runs`` (n, n_workers),
  and ``boundary_forces/<set>`` (n, 2);
- ``fields/``: ``u`` (n, n_nodes, 2), ``F``, ``P``, ``cauchy`` (n, n_gp, 2, 2), ``void_ratio`` (n, n_gp);
- ``checkpoint/``: the last checkpoint: the fem solver state, each Gauss point's committed REV state
  key, and every distinct committed state's bytes. A run resumed from it continues bitwise-identically.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from coupling.errors import CheckpointError

log = logging.getLogger(__name__)

FORMAT = 1
HISTORY_SCALARS = (
    "step",
    "load_factor",
    "iterations",
    "residual",
    "energy",
    "wall_time",
    "rev_runs",
    "saved_runs",
    "dem_steps",
    "yade_time",
    "switch_time",
    "cuts",
    "noise_floor",
)


@dataclass
class Checkpoint:
    """Everything needed to continue a run: fem's solver state and the committed REV states."""

    step: int
    solver: dict[str, np.ndarray]
    keys: dict[int, str]
    states: dict[str, bytes]
    committed_F: np.ndarray


@dataclass
class RunData:
    """History and fields of a run, kept in memory between checkpoints (see the module docstring)."""

    config: dict
    nodes: np.ndarray
    elements: np.ndarray
    element_type: str
    history: dict[str, list] = field(default_factory=dict)
    boundary_forces: dict[str, list] = field(default_factory=dict)
    fields: dict[str, list] = field(default_factory=dict)

    @property
    def n_records(self) -> int:
        return len(self.history.get("step", []))

    def append(self, row: dict, forces: dict[str, np.ndarray], fields: dict[str, np.ndarray]) -> None:
        for name, value in row.items():
            self.history.setdefault(name, []).append(np.asarray(value))
        for name, value in forces.items():
            self.boundary_forces.setdefault(name, []).append(np.asarray(value, dtype=float))
        for name, value in fields.items():
            self.fields.setdefault(name, []).append(np.asarray(value, dtype=float))

    def write(self, path: Path, *, status: str, message: str = "", checkpoint: Checkpoint | None = None) -> None:
        """Write everything to ``path`` atomically (temporary file in the same folder, then rename)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            with h5py.File(tmp, "w") as h5:
                h5.attrs["format"] = FORMAT
                h5.attrs["config"] = json.dumps(self.config, sort_keys=True)
                h5.attrs["status"] = status
                h5.attrs["message"] = message
                mesh = h5.create_group("mesh")
                mesh["nodes"], mesh["elements"] = self.nodes, self.elements
                mesh.attrs["element_type"] = self.element_type
                history = h5.create_group("history")
                for name, values in self.history.items():
                    history[name] = np.stack(values)
                forces = history.create_group("boundary_forces")
                for name, values in self.boundary_forces.items():
                    forces[name] = np.stack(values)
                fields = h5.create_group("fields")
                for name, values in self.fields.items():
                    fields.create_dataset(name, data=np.stack(values), compression="gzip", compression_opts=1)
                if checkpoint is not None:
                    _write_checkpoint(h5.create_group("checkpoint"), checkpoint)
                h5.flush()
            with open(tmp, "rb") as handle:
                os.fsync(handle.fileno())
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def truncate(self, n_records: int) -> None:
        """Keep the first ``n_records`` rows (resuming drops what came after the checkpoint)."""
        for table in (self.history, self.boundary_forces, self.fields):
            for name in table:
                del table[name][n_records:]


def _write_checkpoint(group, checkpoint: Checkpoint) -> None:
    group.attrs["step"] = checkpoint.step
    solver = group.create_group("solver")
    for name, value in checkpoint.solver.items():
        solver[name] = np.asarray(value)
    group["committed_F"] = checkpoint.committed_F
    points = np.array(sorted(checkpoint.keys), dtype=np.int64)
    group["gauss_points"] = points
    group["keys"] = np.array([checkpoint.keys[g] for g in points], dtype="S32")
    states = group.create_group("states")
    for key, blob in checkpoint.states.items():
        states[key] = np.frombuffer(blob, dtype=np.uint8)


def load_run(path: Path) -> tuple[RunData, Checkpoint | None, str]:
    """Read ``run.h5``: the run's data, its last checkpoint (or None) and its status."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no run file to resume from")
    try:
        with h5py.File(path, "r") as h5:
            if h5.attrs.get("format") != FORMAT:
                raise CheckpointError(f"{path}: run file format {h5.attrs.get('format')!r}, expected {FORMAT}")
            data = RunData(
                config=json.loads(h5.attrs["config"]),
                nodes=h5["mesh/nodes"][()],
                elements=h5["mesh/elements"][()],
                element_type=str(h5["mesh"].attrs["element_type"]),
            )
            for name, values in h5["history"].items():
                if isinstance(values, h5py.Dataset):
                    data.history[name] = list(values[()])
            for name, values in h5["history/boundary_forces"].items():
                data.boundary_forces[name] = list(values[()])
            for name, values in h5["fields"].items():
                data.fields[name] = list(values[()])
            checkpoint = None
            if "checkpoint" in h5:
                group = h5["checkpoint"]
                keys = [k.decode() for k in group["keys"][()]]
                checkpoint = Checkpoint(
                    step=int(group.attrs["step"]),
                    solver={name: value[()] for name, value in group["solver"].items()},
                    keys=dict(zip((int(g) for g in group["gauss_points"][()]), keys, strict=True)),
                    states={key: value[()].tobytes() for key, value in group["states"].items()},
                    committed_F=group["committed_F"][()],
                )
            return data, checkpoint, str(h5.attrs["status"])
    except (OSError, KeyError) as error:
        raise CheckpointError(f"{path}: unreadable run file ({error})") from error


@dataclass
class RunOutput:
    """What run_two_scale returns: the solve's result, the run's data and where it was written."""

    path: Path
    data: RunData
    result: object
    wall_time: float
    material_stats: dict


def _format_duration(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "?"
    minutes, secs = divmod(round(float(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else (f"{minutes}m{secs:02d}s" if minutes else f"{secs}s")


def run_two_scale(
    problem,
    stepping,
    newton,
    out_dir: Path,
    *,
    checkpoint_every: int = 5,
    resume: bool = False,
    config: dict | None = None,
):
    """Solve ``problem`` (whose material is a DemMaterial) and write ``out_dir/run.h5``.

    One progress line per converged step goes to the ``coupling.run`` logger (step, load factor,
    Newton iterations and residuals, REV runs, wall time, estimated time left); the same figures
    go to the history, written (atomically) after every converged step. Every ``checkpoint_every``
    steps and at the end, the solver state and every Gauss point's committed REV state become the
    file's checkpoint (the last one is rewritten with the history until the next). With ``resume``,
    the run continues from the file's checkpoint; the material must have been created from it
    (``DemMaterial(..., states=..., committed_F=...)``, see :func:`material_arguments`).
    Returns a RunOutput; a solve that fails writes status "failed" with the last checkpoint and re-raises.
    """
    from fem import solver as fem_solver
    from fem.errors import ConvergenceError

    if not isinstance(checkpoint_every, int) or checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be a positive int, got {checkpoint_every!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "run.h5"
    material = problem.material
    mesh = problem.mesh
    config = dict(config or {})
    start_state = None
    checkpoint: Checkpoint | None = None
    if resume:
        data, checkpoint, _status = load_run(path)
        if checkpoint is None:
            raise CheckpointError(f"{path}: the run has no checkpoint to resume from")
        if data.config != json.loads(json.dumps(config, sort_keys=True)):
            raise CheckpointError(f"{path}: the run was made with another configuration; cannot resume it")
        data.truncate(checkpoint.step + 1)
        start_state = fem_solver.SolverState.from_arrays(checkpoint.solver)
        log.info("resuming %s from the checkpoint at step %d", path, checkpoint.step)
    else:
        data = RunData(config, np.asarray(mesh.nodes), np.asarray(mesh.elements), mesh.element_type)
        n_gp = material.n_gauss_points
        initial = np.asarray(problem.initial_stress if problem.initial_stress is not None else np.zeros((2, 2)))
        data.append(
            _row(0, 0.0, 0, np.nan, np.nan, 0.0, None, None, 0, material.pool.n_workers),
            {},
            {
                "u": np.zeros_like(mesh.nodes, dtype=float),
                "F": np.tile(np.eye(2), (n_gp, 1, 1)),
                "P": np.tile(initial, (n_gp, 1, 1)),
                "cauchy": np.tile(initial, (n_gp, 1, 1)),
                "void_ratio": material.void_ratio,
            },
        )
    first_load_factor = 0.0 if start_state is None else float(start_state.load_factor)
    started = time.perf_counter()
    previous = dataclasses.replace(material.stats.total)
    previous_workers = [dataclasses.replace(w) for w in material.stats.per_worker]
    step_started = [time.perf_counter()]

    def on_step(record, fields):
        nonlocal previous, previous_workers, checkpoint
        now = time.perf_counter()
        total = material.stats.total
        delta = dataclasses.replace(total)
        for name in delta.__dataclass_fields__:
            setattr(delta, name, getattr(total, name) - getattr(previous, name))
        worker_runs = [w.runs - p.runs for w, p in zip(material.stats.per_worker, previous_workers, strict=True)]
        previous = dataclasses.replace(total)
        previous_workers = [dataclasses.replace(w) for w in material.stats.per_worker]
        wall = now - step_started[0]
        step_started[0] = now
        residuals = list(record.residuals)
        energies = list(getattr(record, "energies", []) or [np.nan])
        data.append(
            _row(
                record.step,
                record.load_factor,
                record.iterations,
                residuals[-1] if residuals else np.nan,
                energies[-1],
                wall,
                delta,
                record,
                getattr(record, "cuts", 0),
                material.pool.n_workers,
                worker_runs,
            ),
            record.boundary_forces,
            {
                "u": fields.displacement,
                "F": fields.F,
                "P": fields.P,
                "cauchy": fields.cauchy,
                "void_ratio": material.void_ratio,
            },
        )
        elapsed = now - started
        remaining = (1.0 - record.load_factor) / max(record.load_factor - first_load_factor, 1e-300)
        eta = elapsed * remaining if record.load_factor < 1.0 else 0.0
        log.info(
            "step %d  load %.4f  Newton %d (residuals %s)  REV runs %d (+%d shared)  split %s  %.1f s  ETA %s",
            record.step,
            record.load_factor,
            record.iterations,
            " ".join(f"{r:.1e}" for r in residuals),
            delta.runs,
            delta.saved_runs,
            "/".join(str(r) for r in worker_runs),
            wall,
            _format_duration(eta),
        )
        if record.step % checkpoint_every == 0 or record.load_factor >= 1.0 - 1e-12:
            checkpoint = _take_checkpoint(record.step, fields.state, material)
        # Every step: a killed run keeps its history and fields up to its last converged step
        # (a resume restarts from the last checkpoint and recomputes the steps after it identically).
        data.write(path, status="running", checkpoint=checkpoint)

    try:
        result = fem_solver.solve(problem, stepping, newton, start=start_state, on_step=on_step)
    except ConvergenceError as error:
        # The converged steps are valid results: "stopped", with the reason.
        data.write(path, status="stopped", message=str(error), checkpoint=checkpoint)
        raise
    except BaseException as error:
        data.write(path, status="failed", message=f"{type(error).__name__}: {error}", checkpoint=checkpoint)
        raise
    checkpoint = _take_checkpoint(result.state.step, result.state, material)
    data.write(path, status="complete", checkpoint=checkpoint)
    wall_time = time.perf_counter() - started
    stats = material.stats.as_dict()
    log.info(
        "run complete: %d steps, %.1f s, %d REV runs (%d shared), %d DEM steps, workers %.0f %% of the time in YADE",
        data.n_records - 1,
        wall_time,
        stats["total"]["runs"],
        stats["total"]["saved_runs"],
        stats["total"]["dem_steps"],
        100.0 * stats["total"]["step_time"] / max(wall_time * material.pool.n_workers, 1e-300),
    )
    return RunOutput(path, data, result, wall_time, stats)


def _row(step, load_factor, iterations, residual, energy, wall, delta, record, cuts, n_workers, worker_runs=None):
    mean = getattr(record, "mean_cauchy", None)
    return {
        "step": int(step),
        "load_factor": float(load_factor),
        "iterations": int(iterations),
        "residual": float(residual),
        "energy": float(energy),
        "wall_time": float(wall),
        "rev_runs": 0 if delta is None else int(delta.runs),
        "saved_runs": 0 if delta is None else int(delta.saved_runs),
        "dem_steps": 0 if delta is None else int(delta.dem_steps),
        "yade_time": 0.0 if delta is None else float(delta.step_time),
        "switch_time": 0.0 if delta is None else float(delta.restore_time + delta.save_time),
        "cuts": int(cuts),
        "noise_floor": bool(getattr(record, "noise_floor", False)),
        "mean_cauchy": np.full((2, 2), np.nan) if mean is None else np.asarray(mean, dtype=float),
        "worker_runs": np.asarray(worker_runs if worker_runs is not None else [0] * n_workers, dtype=np.int64),
    }


def _take_checkpoint(step: int, state, material) -> Checkpoint:
    keys, states = material.export_states()
    return Checkpoint(
        step=int(step),
        solver=state.to_arrays(),
        keys=keys,
        states=states,
        committed_F=material.committed_F.copy(),
    )


def material_arguments(path: Path) -> dict:
    """Keyword arguments that recreate a DemMaterial at the checkpoint of ``path`` (for resuming)."""
    _data, checkpoint, _status = load_run(Path(path))
    if checkpoint is None:
        raise CheckpointError(f"{path}: the run has no checkpoint to resume from")
    return {"states": (checkpoint.keys, checkpoint.states), "committed_F": checkpoint.committed_F}
