"""What running a settling's windows in one live scene (yade_rev.pending.run_on) saves, measured in one run.

A settling (coupling.store) runs a committed state on at rest, window after window of min_steps, while the
last window moved its stress. At the peer's loading rate (bench/peer: min_steps = 2) each window was an
``advance`` that restored the last window's end and saved its own; ``run_on`` restores once, runs the windows
in the live scene and saves the last end. Both ways, interleaved and repeated (medians), from one loaded
400-disc state (five loading increments of the shipped cases' protocol, no relaxation), for windows of 2 and
100 DEM steps; printed: the milliseconds per settling, where they go, the ratio, and whether every window's
P is bitwise the same.

    PYTHONPATH=. /usr/bin/python3 bench/bench_settling.py [--repeat 5] [--windows 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import statistics
import time

import numpy as np

from yade_rev import Rev, RevSpec, pending

INCREMENT = np.array([[4e-4, 0.0], [0.0, -1e-3]])


def by_advance(rev: Rev, state, n_steps: int, windows: int) -> tuple[float, dict, list]:
    """The old way: one advance (restore, run, save) a window; wall time, its parts, the windows' P."""
    started, parts, stresses = time.perf_counter(), {"restore": 0.0, "save": 0.0, "DEM": 0.0}, []
    for _ in range(windows):
        result, state = rev.advance(state, np.zeros((2, 2)), keep_state=True, n_steps=n_steps)
        parts["restore"] += result.restore_time
        parts["save"] += result.save_time
        parts["DEM"] += result.step_time
        stresses.append(result.P)
    return time.perf_counter() - started, parts, stresses


def in_one_scene(rev: Rev, state, n_steps: int, windows: int) -> tuple[float, dict, list]:
    """run_on: one restore, the windows, one save."""
    started = time.perf_counter()
    _, results, _, switch_time = pending.run_on(rev, state, n_steps=n_steps, go_on=lambda r: True, max_windows=windows)
    parts = {"switch and save": switch_time, "DEM": sum(r.step_time for r in results)}
    return time.perf_counter() - started, parts, [r.P for r in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--windows", type=int, default=5)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    spec = RevSpec(n_discs=400)
    spec = dataclasses.replace(spec, quasi_static=spec.quasi_static.loading_only())
    rev = Rev(spec)
    state = rev.reference
    for _ in range(5):
        state = rev.advance(state, INCREMENT)[1]
    for n_steps in (2, 100):
        rows = {"advance a window": [], "run_on": []}
        same = True
        for _ in range(args.repeat):
            old = by_advance(rev, state, n_steps, args.windows)
            new = in_one_scene(rev, state, n_steps, args.windows)
            rows["advance a window"].append(old)
            rows["run_on"].append(new)
            same &= all(np.array_equal(a, b) for a, b in zip(old[2], new[2], strict=True))
        print(f"\n{args.windows} windows of {n_steps} DEM steps at rest, 400 discs, median of {args.repeat}")
        walls = {name: statistics.median(row[0] for row in found) for name, found in rows.items()}
        for name, found in rows.items():
            parts = ", ".join(f"{k} {statistics.median(row[1][k] for row in found) * 1e3:.1f}" for k in found[0][1])
            print(f"  {name:17s} {walls[name] * 1e3:7.1f} ms ({parts} ms)")
        print(
            f"  run_on / advance: {walls['run_on'] / walls['advance a window']:.2f}; every window's P bitwise: {same}"
        )


if __name__ == "__main__":
    main()
