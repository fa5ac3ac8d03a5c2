"""Why a worker's DEM step slows down over a run: the heap, not the REV's state (yade_rev.allocator).

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/heap_churn.py [--cycles N] [--capacity S] [CASE]
    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/heap_churn.py --states RUN_FOLDER [CASE]

The first form, once per allocator (glibc's malloc, jemalloc and tcmalloc when installed, each in a fresh
process started with its ``LD_PRELOAD``): eight states of CASE's REV (default biaxial-drained-rough: 400
discs) a little apart, then N cycles (default 1500) of what a worker does: restore one of them (into S live
scenes, default 10, a worker's for 8 points), run 60 DEM steps, save, keeping the last 50 saves; every 250
cycles the median cost of a DEM step of three fixed 400-step runs and the cycles' own cost. The second form: the
committed states of a run's checkpoint (its last step), each restored in this fresh process and stepped
400 times at rest after 20 steps, against the reference state: whether late states step slower by
themselves. The seventeenth session's numbers are in logs/heap-churn-s17.log.
"""

from __future__ import annotations

import argparse
import ctypes.util
import logging
import os
import subprocess
import sys
import time

import numpy as np

import yade_rev
from bench.diagnosis.short_run_cost import INCREMENT, spread_states
from cases.config import load_case
from coupling.runfile import read_run
from yade_rev import live, omega, restore_gate, scene

log = logging.getLogger("bench.diagnosis.heap_churn")
ALLOCATORS = {"system": None, "jemalloc": "jemalloc", "tcmalloc": "tcmalloc_minimal"}


def churn(rev: yade_rev.Rev, cycles: int) -> None:
    """Restore-run-save cycles among eight states; every 250, log the fixed runs' cost per DEM step and the
    cycles' own cost."""
    states = spread_states(rev)

    def fixed_runs() -> float:
        """The median cost of a DEM step (us) of three 400-step runs, one from each of the first states."""
        costs = []
        for state in states[:3]:
            rev.restore(state)
            result = rev.deform(INCREMENT * 0.1, n_steps=400, relax=False)
            costs.append(1e6 * result.step_time / result.dem_steps)
        return float(np.median(costs))

    rng = np.random.default_rng(0)
    kept = []
    log.info("cycle 0: %.0f us a DEM step", fixed_runs())
    started = time.perf_counter()
    for cycle in range(1, cycles + 1):
        rev.restore(states[rng.integers(8)])
        rev.deform(INCREMENT * 0.1 * rng.uniform(0.5, 1.5), n_steps=60, relax=False)
        kept = [*kept[-49:], rev.save()]
        if cycle % 250 == 0:
            per_cycle = 1e3 * (time.perf_counter() - started) / 250
            log.info("cycle %d: %.0f us a DEM step; the last 250 cycles %.1f ms each", cycle, fixed_runs(), per_cycle)
            started = time.perf_counter()


def step_cost(spec, label: str) -> None:
    """Time 400 DEM steps at rest of the live scene (after 20), with its contact count."""
    O = omega()
    restore_gate.replace_engines(spec)
    scene.set_velgrad(np.zeros((2, 2)))
    contacts = sum(1 for i in O.interactions if i.isReal)
    for _ in range(20):
        O.step()
    started = time.perf_counter()
    for _ in range(400):
        O.step()
    cost = (time.perf_counter() - started) / 400
    strain = np.abs(scene.deformation_gradient() - np.eye(2)).max()
    log.info("%s: %.0f us a DEM step; %d contacts; max |F - I| %.3f", label, 1e6 * cost, contacts, strain)


def states_of_run(rev: yade_rev.Rev, folder: str) -> None:
    checkpoint = read_run(os.path.join(folder, "run.h5")).checkpoint
    if checkpoint is None:
        raise SystemExit(f"{folder}/run.h5 has no checkpoint: expected a run's folder with its REV states")
    rev.restore(rev.reference)
    step_cost(rev.spec, "reference")
    for k, blob in enumerate(list(checkpoint.states.values())[:8]):
        rev.restore(yade_rev.RevState.from_bytes(blob, trust=True))
        step_cost(rev.spec, f"committed state {k} (step {checkpoint.step})")


def compare_allocators(options: argparse.Namespace) -> None:
    for name, library in ALLOCATORS.items():
        soname = library and ctypes.util.find_library(library)
        if library and not soname:
            log.info("%s: not installed, skipped", name)
            continue
        env = {**os.environ, "LD_PRELOAD": soname or ""}
        log.info("%s (LD_PRELOAD=%s):", name, soname or "")
        command = [sys.executable, __file__, "--child", "--cycles", str(options.cycles)]
        subprocess.run([*command, "--capacity", str(options.capacity), options.case], env=env, check=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="heap_churn.py")
    parser.add_argument("case", nargs="?", default="biaxial-drained-rough")
    parser.add_argument("--cycles", type=int, default=1500)
    parser.add_argument("--capacity", type=int, default=10)
    parser.add_argument("--states", metavar="RUN_FOLDER")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.cycles < 1 or options.capacity < 0:
        parser.error(f"--cycles {options.cycles} --capacity {options.capacity}: expected >= 1 and >= 0")
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    if options.child or options.states:
        live.set_capacity(options.capacity)
        rev = yade_rev.Rev(load_case(options.case).rev_spec)
        if options.states:
            states_of_run(rev, options.states)
        else:
            churn(rev, options.cycles)
    else:
        compare_allocators(options)
