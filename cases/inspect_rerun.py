"""The views of ``cases inspect`` that run steps of the run's case again, watched: ``newton`` and ``balance``.

The steps run in memory, from the run's checkpoint (its committed REV states, as a resume would) or from
the start, with the run's own resolved case (its config.toml); nothing in the run folder changes. They
watch through the library's public hooks: fem.solve's observer (fem.observer) and the pool's timing
callback (coupling.exchange.Exchanging.timing).

- newton: every attempt of the steps rerun, its iterates' residuals and largest |dF|, step lengths and
  line-search trials, and the cuts.
- balance: where the wall time goes between the workers and the FEM process: the REV runs split between
  the workers as run.h5 recorded them and, with --rerun N, N steps timed call by call.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from cases import build
from cases.build import make_mesh
from cases.errors import CaseError
from cases.inspect_folder import View, case_of, read, run_file, with_checkpoint
from cases.runner import make_material, with_pool, with_workers
from coupling.exchange import PoolCall
from coupling.pools import owner_of
from fem.assembly import Assembler
from fem.errors import ConvergenceError
from fem.observer import AttemptEnded, AttemptStarted, Cut, IterateEvaluated, LineSearchTrial, Recording, StepLength
from fem.solver import SolverState, solve


class _Enough(Exception):
    """The steps asked for are done (raised from fem's on_step to end the solve there)."""


@dataclasses.dataclass
class Rerun:
    """What a rerun did: its step records, its wall time (s), the material's CallStats per worker, and the
    reason it stopped early ("" when it ran every step asked)."""

    records: list
    wall_time: float
    per_worker: list
    stopped: str = ""


def rerun(folder: Path, options: argparse.Namespace, steps: int, observer=None, timing=None) -> Rerun:
    """Run ``steps`` steps of the folder's case again (options.start: from the checkpoint or the start),
    with pool options.pool and options.workers when given, telling ``observer`` (fem) and ``timing`` (pool)."""

    case = with_pool(with_workers(case_of(folder), options.workers), options.pool)
    if case.pool.kind == "mpi":
        raise CaseError("--pool mpi: the views rerun steps in this process; choose inprocess or process")
    mesh = build.prepare(case)
    start = resume_from = None
    if options.start == "checkpoint":
        start = SolverState.from_arrays(with_checkpoint(folder, "rerun").checkpoint.solver)
        if start.milestone >= len(case.stepping.milestones):
            raise CaseError(
                f"{folder}: its checkpoint is the run's end (load factor {start.load_factor:g}): nothing to rerun "
                "after it; --from start reruns its first steps"
            )
        resume_from = run_file(folder)
    records: list = []

    def on_step(record, fields) -> None:
        records.append(record)
        if len(records) >= steps:
            raise _Enough

    material = make_material(
        case, mesh.n_gauss_points, resume_from=resume_from, trust_states=options.trust_states
    )  # fmt: skip
    started, stopped = time.perf_counter(), ""
    try:
        material.pool.timing = timing
        problem = build.problem(case, material, mesh)
        try:
            solve(problem, case.stepping, case.newton, start=start, on_step=on_step, keep_fields=False,
                  observer=observer)  # fmt: skip
            stopped = f"the run ended after {len(records)} step(s)"
        except _Enough:
            pass
        except ConvergenceError as error:
            stopped = f"stopped: {' '.join(str(error).split())}"
        return Rerun(records, time.perf_counter() - started, list(material.stats.per_worker), stopped)
    finally:
        material.close()


def _iterate_line(event: IterateEvaluated, committed_F: np.ndarray | None) -> str:
    line = f"    it {event.k:2d}{' (predictor)' if event.predictor else ''}: residual {event.residual:.3e}"
    lin = event.linearisation
    if lin is not None and committed_F is not None:
        dF = np.abs(lin.evaluation.F - committed_F).reshape(len(committed_F), -1).max(axis=1)
        line += f"  max|dF| {dF.max():.2e} at GP {int(dF.argmax())}"
    return line


def show_newton(folder: Path, options: argparse.Namespace) -> list[str]:
    """Reruns --steps steps of the run (from its checkpoint, or --from start) and shows every attempt: what
    started it (the step's first, a cut, the fresh tangent, stabilised), each iterate's relative residual
    and largest |F - F_committed| over the Gauss points, the step length taken and the line-search trials
    (s: the measure's ratio to its value at s = 0), and how the attempt ended."""

    recording = Recording()
    done = rerun(folder, options, options.steps, observer=recording)
    gradient = Assembler(make_mesh(case_of(folder))).deformation_gradient
    lines = [f"{folder}: {len(done.records)} step(s) rerun from the {options.start} in {done.wall_time:.1f} s"]
    committed_F, trials = None, []
    for event in recording.events:
        if isinstance(event, AttemptStarted):
            committed_F = gradient(event.committed)
            lines.append(f"  step {event.step} to lam={event.lam:.6g} by {event.increment:.4g} ({event.kind} attempt)")
        elif isinstance(event, IterateEvaluated):
            lines.append(_iterate_line(event, committed_F))
        elif isinstance(event, LineSearchTrial):
            trials.append(f"s={event.s:.3g}: {event.value:+.2f}")
        elif isinstance(event, StepLength):
            shown = f" (trials {', '.join(trials)})" if trials else ""
            lines.append(f"         step length {event.step_length:.3g}{shown}")
            trials = []
        elif isinstance(event, AttemptEnded):
            end = f"{event.outcome.value} at iterate {event.iterations}" if event.succeeded else event.message
            lines.append(f"    {'done' if event.succeeded else 'failed'}: {end} ({event.wall_time:.1f} s)")
        elif isinstance(event, Cut):
            lines.append(f"    -> {event.action} (next increment {event.next_increment:.4g})")
    if done.stopped:
        lines.append(done.stopped)
    return lines


def split_by_weight(weights: np.ndarray, n_workers: int) -> np.ndarray:
    """The worker of each point (n_points,): largest weight first, each to the least loaded worker so far."""
    owner = np.zeros(len(weights), dtype=int)
    load = np.zeros(n_workers)
    for point in np.argsort(-weights, kind="stable"):
        owner[point] = int(load.argmin())
        load[owner[point]] += weights[point]
    return owner


def _recorded(folder: Path, n_workers: int) -> list[str]:
    """What run.h5 says of the split: REV runs per worker, YADE's share of the wall time, and the split a
    point's cost (its summed max|dF| per step, to which its DEM steps are proportional) would allow."""

    run = read(folder)
    wall, yade = np.nansum(run.column("wall_time")[1:]), np.nansum(run.column("yade_time")[1:])
    lines = [f"{folder}: recorded by the run: {run.n_records - 1} step(s) in {wall:.1f} s, YADE stepping {yade:.1f} s"]
    per_worker = run.column("worker_runs")
    if per_worker is not None and per_worker.ndim == 2 and per_worker.shape[1]:
        runs = per_worker[1:].sum(axis=0)
        imbalance = runs.max() / runs.mean() if runs.mean() > 0 else float("nan")
        lines.append(f"  REV runs per worker {runs.astype(int).tolist()}: busiest over mean {imbalance:.3f}")
    F = run.F
    weights = np.abs(np.diff(F, axis=0)).max(axis=(2, 3)).sum(axis=0)
    if weights.sum() > 0:
        points = np.arange(len(weights))

        def imbalance_of(owner: np.ndarray) -> float:
            return float(np.bincount(owner, weights, n_workers).max() / (weights.sum() / n_workers))

        robin, weighted = imbalance_of(owner_of(points, n_workers)), imbalance_of(split_by_weight(weights, n_workers))
        lines.append(
            f"  estimated from the increments, {n_workers} workers: busiest over mean, round robin {robin:.3f}, "
            f"split by weight {weighted:.3f}"
        )
    return lines


def _measured(done: Rerun, calls: list, recording: Recording) -> list[str]:
    """The rerun's wall time by pool call, its evaluations' makespan against a perfect split, each worker."""
    in_pool = sum(call.wall_time for call in calls)
    iterates, trials = len(recording.of(IterateEvaluated)), len(recording.of(LineSearchTrial))
    lines = [
        f"rerun of {len(done.records)} step(s): {done.wall_time:.2f} s; the FEM process outside pool calls "
        f"{done.wall_time - in_pool:.2f} s ({iterates} iterates, {trials} line-search trials), pool calls "
        f"{in_pool:.2f} s"
    ]
    for name in sorted({call.name for call in calls}):
        walls = [call.wall_time for call in calls if call.name == name]
        lines.append(f"  {name:<14} {len(walls):5d} call(s) {sum(walls):8.2f} s")
    evaluations = [call for call in calls if call.name == "evaluate"]
    if evaluations:
        walls = np.array([call.worker_wall for call in evaluations])
        steps = np.array([call.dem_steps for call in evaluations], dtype=float)
        busiest, mean = walls.max(axis=1).sum(), walls.mean(axis=1).sum()
        total = sum(call.wall_time for call in evaluations)
        lines.append(
            f"  evaluations: busiest worker {busiest:.2f} s, mean worker {mean:.2f} s (makespan over mean "
            f"{busiest / mean if mean else float('nan'):.3f}); outside the workers' own time {total - busiest:.2f} s"
        )
        lines.append(
            f"  DEM steps: busiest worker {int(steps.max(axis=1).sum())}, mean {steps.mean(axis=1).sum():.0f}; "
            f"per worker {steps.sum(axis=0).astype(int).tolist()}"
        )
    for worker, stats in enumerate(done.per_worker):
        lines.append(
            f"  worker {worker}: own wall {stats.wall_time:.2f} s, {stats.runs} REV runs, {stats.dem_steps} DEM steps; "
            f"stepping {stats.step_time:.2f} s, restores and saves {stats.restore_time + stats.save_time:.2f} s"
        )
    if done.stopped:
        lines.append(f"  ({done.stopped})")
    return lines


def show_balance(folder: Path, options: argparse.Namespace) -> list[str]:
    """Where a run's wall time goes between the workers and the FEM process. From run.h5: the REV runs each
    worker did and the imbalance a split by each point's cost could remove (round robin against a greedy
    split by weight, for --workers or 2 workers). With --rerun N it RUNS N steps of the case again (in
    memory, from the start or --from checkpoint; with --pool and --workers) and times every pool call: the
    FEM process outside them, each worker's own time, REV runs and DEM steps, and the makespan of the
    evaluations against the mean worker's (what a perfect split would take)."""

    lines = _recorded(folder, options.workers or 2)
    if options.rerun:
        calls: list[PoolCall] = []
        recording = Recording()
        done = rerun(folder, options, options.rerun, observer=recording, timing=calls.append)
        lines += _measured(done, calls, recording)
    return lines


def rerun_options(parser: argparse.ArgumentParser, start: str) -> None:
    parser.add_argument(
        "--from", dest="start", choices=("checkpoint", "start"), default=start, help=f"where to rerun from ({start})"
    )
    parser.add_argument("--pool", choices=("inprocess", "process"), help="the pool of the rerun (the case's)")
    parser.add_argument("--workers", type=int, help="the workers of the rerun (the case's)")
    parser.add_argument(
        "--trust-states", action="store_true", help="read REV states signed by another user (a run made elsewhere)"
    )


def _newton_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=1, help="steps to rerun (default 1)")
    rerun_options(parser, "checkpoint")


def _balance_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rerun", type=int, default=0, metavar="N", help="run N steps of the case again, timed")
    rerun_options(parser, "start")


VIEWS = (
    View("newton", "rerun steps from the checkpoint: every attempt, iterate, step length, line-search trial",
         _newton_options, show_newton),
    View("balance", "where the wall time went between workers and FEM (--rerun N runs N steps again, timed)",
         _balance_options, show_balance),
)  # fmt: skip
