"""Where a run's wall time goes between the workers and the FEM process: every pool call timed.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/balance.py run CASE [cases run options, e.g. --workers 2]
    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/balance.py --weights RUN_FOLDER [--workers N]

The arguments are those of ``python3 -m cases``. In this (the FEM) process every call of the pool
(``coupling.pools._Exchanging``: evaluate, commit, revert, ...) is timed, and for each evaluate the workers'
own wall time and DEM steps (their replies' ``CallStats``). At the end it logs: the run's wall time; how much
of it the FEM process spent outside pool calls; the pool calls' wall; the sum over evaluations of the busiest
worker's wall (the makespan) against the mean worker's (what a perfect split would take) and the same in DEM
steps (independent of the machine's load); each worker's own wall, REV runs and DEM steps with their stepping,
restore and save times; and the rest of the evaluations' wall (pickling, pipes, waiting).

``--weights`` estimates, from a run's committed F, what a split by cost rather than round robin could gain: a
point's DEM steps are proportional to its increments (steps_per_strain * max|dF|), so its weight is the sum over
steps of max|F_n - F_n-1|; it logs the round-robin split's busiest worker over the mean and that of a greedy
split by weight (largest first, to the least loaded worker), a static split that knows the costs in advance.
"""

from __future__ import annotations

import argparse
import atexit
import logging
import sys
import time

import numpy as np

from cases.cli import main as cases_main
from coupling import pools
from coupling.pools import owner_of
from coupling.protocol import CallStats
from coupling.runfile import read_run

log = logging.getLogger("bench.diagnosis.balance")
_calls: dict[str, list[float]] = {}
_evaluations: list[tuple[float, list[float], list[int]]] = []
_per_worker: dict[int, CallStats] = {}
_start = time.perf_counter()


def _timed(name, method):
    def wrapped(self, *args, **kwargs):
        t0 = time.perf_counter()
        result = method(self, *args, **kwargs)
        wall = time.perf_counter() - t0
        _calls.setdefault(name, []).append(wall)
        if name == "evaluate":
            replies = [reply for reply in result if reply is not None]
            _evaluations.append(
                (wall, [reply.stats.wall_time for reply in replies], [reply.stats.dem_steps for reply in replies])
            )
            for reply in replies:
                _per_worker.setdefault(reply.worker, CallStats()).add(reply.stats)
        return result

    return wrapped


def report() -> None:
    """Log where the wall time went (see the module's docstring)."""
    total = time.perf_counter() - _start
    in_pool = sum(sum(walls) for walls in _calls.values())
    log.info("run %.1f s: FEM process outside pool calls %.1f s, pool calls %.1f s", total, total - in_pool, in_pool)
    for name, walls in sorted(_calls.items()):
        log.info("  %-14s %5d calls %8.1f s", name, len(walls), sum(walls))
    if not _evaluations:
        return
    walls = np.array([w for w, _, _ in _evaluations])
    width = max(len(t) for _, t, _ in _evaluations)
    times = np.array([t + [0.0] * (width - len(t)) for _, t, _ in _evaluations])
    steps = np.array([s + [0] * (width - len(s)) for _, _, s in _evaluations], dtype=float)
    busiest, mean = times.max(axis=1).sum(), times.mean(axis=1).sum()
    log.info(
        "evaluations %d: wall %.1f s; busiest worker %.1f s, mean worker %.1f s (makespan / mean %.3f); "
        "outside the workers' own wall %.1f s",
        len(walls),
        walls.sum(),
        busiest,
        mean,
        busiest / mean,
        walls.sum() - busiest,
    )
    for worker, stats in sorted(_per_worker.items()):
        log.info(
            "worker %d: own wall %.1f s, %d runs, %d DEM steps; stepping %.1f s (%.0f us a step), restores %.1f s, "
            "saves %.1f s (%.2f ms a run)",
            worker,
            stats.wall_time,
            stats.runs,
            stats.dem_steps,
            stats.step_time,
            1e6 * stats.step_time / max(stats.dem_steps, 1),
            stats.restore_time,
            stats.save_time,
            1e3 * (stats.restore_time + stats.save_time) / max(stats.runs, 1),
        )
    busiest_steps, mean_steps = steps.max(axis=1).sum(), steps.mean(axis=1).sum()
    log.info(
        "DEM steps: busiest worker %d, mean %d (makespan / mean %.3f); per worker in all %s",
        busiest_steps,
        mean_steps,
        busiest_steps / mean_steps,
        steps.sum(axis=0).astype(int).tolist(),
    )


def split_by_weight(weights: np.ndarray, n_workers: int) -> np.ndarray:
    """Worker of each point (n_points,): largest weight first, each to the least loaded worker so far."""
    owner = np.zeros(len(weights), dtype=int)
    load = np.zeros(n_workers)
    for point in np.argsort(-weights, kind="stable"):
        owner[point] = int(load.argmin())
        load[owner[point]] += weights[point]
    return owner


def weights_report(folder: str, n_workers: int) -> None:
    """Log the estimated imbalance of the round-robin split and of a split by weight (module docstring)."""
    F = np.asarray(read_run(f"{folder}/run.h5", checkpoint=False).F)  # (n_records, n_gp, 2, 2)
    weights = np.abs(np.diff(F, axis=0)).max(axis=(2, 3)).sum(axis=0)
    points = np.arange(len(weights))

    def imbalance(owner: np.ndarray) -> float:
        return float(np.bincount(owner, weights, n_workers).max() / (weights.sum() / n_workers))

    log.info("weights over the mean: %s", np.round(weights / weights.mean(), 2).tolist())
    log.info(
        "busiest worker over the mean, %d workers: round robin %.3f, by weight %.3f",
        n_workers,
        imbalance(owner_of(points, n_workers)),
        imbalance(split_by_weight(weights, n_workers)),
    )


if __name__ == "__main__":
    if sys.argv[1:2] == ["--weights"]:  # otherwise every argument is cases' (--workers too)
        parser = argparse.ArgumentParser(prog="balance.py")
        parser.add_argument("--weights", required=True, metavar="RUN_FOLDER")
        parser.add_argument("--workers", type=int, default=2)
        options = parser.parse_args()
        if options.workers < 1:
            parser.error(f"--workers {options.workers}: expected a whole number >= 1")
        logging.basicConfig(level=logging.INFO, format="%(message)s")
        weights_report(options.weights, options.workers)
        sys.exit(0)
    for _name in ("evaluate", "commit", "revert", "export_states", "setup"):
        setattr(pools._Exchanging, _name, _timed(_name, getattr(pools._Exchanging, _name)))
    atexit.register(report)
    sys.exit(cases_main(sys.argv[1:]))
