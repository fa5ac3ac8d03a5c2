"""What a short REV run costs beyond its DEM steps: the steps after a state switch against a long run's.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/short_run_cost.py [CASE] [--steps N]

CASE (default biaxial-drained-rough: 400 discs) gives the REV spec. In this process, alone: eight states a
little apart (as a worker holds for its points), then, switching among them as a worker does, each restored
(``Rev.restore``) and run N DEM steps (default 52, a run at the peer's loading rate): the restore's time, the
first five steps' and the last twenty's per step; the same spec's long run (2000 steps on one live scene); a
whole ``Rev.deform`` of N steps after a restore; a save. The sixteenth session's rerun in bench/peer/README.md
quotes it (logs/short-run-cost-s16.log).
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

import yade_rev
from cases.config import load_case
from yade_rev import omega

log = logging.getLogger("bench.diagnosis.short_run_cost")
INCREMENT = np.array([[2.0e-4, 0.0], [0.0, -5.0e-4]])


def step_times(n: int) -> np.ndarray:
    """Wall time (s) of each of ``n`` O.step() calls on the live scene, (n,)."""
    O = omega()
    times = np.empty(n)
    for k in range(n):
        started = time.perf_counter()
        O.step()
        times[k] = time.perf_counter() - started
    return times


def spread_states(rev: yade_rev.Rev, n: int = 8) -> list[yade_rev.RevState]:
    """``n`` states a little apart (as a worker holds for its points): the reference loaded by 200 DEM steps
    of INCREMENT x 1, 1.1, 1.2, ..."""
    states = []
    for k in range(n):
        rev.restore(rev.reference)
        rev.deform(INCREMENT * (1 + 0.1 * k), n_steps=200, relax=False)
        states.append(rev.save())
    return states


def main(case_name: str, n_steps: int) -> None:
    rev = yade_rev.Rev(load_case(case_name).rev_spec)
    states = spread_states(rev)
    restores, first, last = [], [], []
    for _ in range(5):
        for state in states:
            restores.append(rev.restore(state))
            times = step_times(n_steps)
            first.append(times[:5].mean())
            last.append(times[-20:].mean())
    log.info(
        "switching among 8 states: restore %.2f ms; then %d steps: the first 5 %.0f us a step, the last 20 %.0f us",
        1e3 * np.mean(restores),
        n_steps,
        1e6 * np.mean(first),
        1e6 * np.mean(last),
    )
    rev.restore(states[0])
    times = step_times(2000)
    log.info(
        "one live scene, 2000 steps: the first 5 %.0f us a step, the last 1000 %.0f us",
        1e6 * times[:5].mean(),
        1e6 * times[-1000:].mean(),
    )
    walls, steps = [], []
    for state in states * 3:
        rev.restore(state)
        result = rev.deform(INCREMENT * 0.1, n_steps=n_steps, relax=False)
        walls.append(result.wall_time)
        steps.append(result.step_time / result.dem_steps)
    log.info(
        "Rev.deform of %d steps after a restore: %.2f ms in all, %.0f us a DEM step in its loops",
        n_steps,
        1e3 * np.mean(walls),
        1e6 * np.mean(steps),
    )
    started = time.perf_counter()
    for _ in range(5):
        rev.save()
    log.info(
        "Rev.save: %.2f ms; %d discs, %d contacts",
        1e3 * (time.perf_counter() - started) / 5,
        len(omega().bodies),
        len(omega().interactions),
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="short_run_cost.py")
    parser.add_argument("case", nargs="?", default="biaxial-drained-rough")
    parser.add_argument("--steps", type=int, default=52)
    options = parser.parse_args()
    if options.steps < 25:
        parser.error(f"--steps {options.steps}: expected at least 25 (the first 5 and the last 20 are timed)")
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    main(options.case, options.steps)
