"""What keeping REV states live in YADE scenes (yade_rev.live) saves, measured in one run.

Two patterns of Newton work at 400 discs (loading only, increments of 1e-4, secant tangent, in-process pool,
one worker), each run with 0 live scenes (restore before every run), 1 (the default) and 16, interleaved and
repeated (medians):
- homogeneous: 4 identical points (one distinct REV), per step a zero increment (no run), then two
  iterates from the committed state: the first can start from the trial accepted last step, still live;
- distinct: 8 points with their own increments, 3 iterates per step: with one scene only the last point's
  state is live, with 16 every point's.
Printed: wall, time in YADE's stepping, restore and save, and wall / stepping (the coupling's overhead).

    PYTHONPATH=. /usr/bin/python3 bench/bench_live_scenes.py [--repeat 3] [--steps 12]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import statistics
import time

import numpy as np

from coupling import DemMaterial, DemSettings
from yade_rev import RevSpec, live

CAPACITIES = (0, 1, 16)
INCREMENT = np.array([[0.3e-4, 0.0], [0.0, -1e-4]])


def one_run(spec: RevSpec, increments: np.ndarray, iterations: int, steps: int) -> tuple[float, object]:
    """Wall time and the material's stats over ``steps`` steps after a first one (not timed)."""
    n_points = len(increments)
    with DemMaterial(spec, n_points, DemSettings(tangent="secant"), pool="inprocess", workers=1) as material:
        F = np.tile(np.eye(2), (n_points, 1, 1))
        material.evaluate(F + increments)  # the secant's first tangent: 5 runs a point, not timed
        material.commit()
        F = F + increments
        before = dataclasses.replace(material.stats.total)
        started = time.perf_counter()
        for _ in range(steps):
            material.evaluate(F)  # the tangent predictor's zero increment: no run
            for iteration in range(iterations):
                material.evaluate(F + increments * (1 + 1e-3 * iteration))
            material.commit()
            F = F + increments * (1 + 1e-3 * (iterations - 1))
        wall = time.perf_counter() - started
        after = material.stats.total
    parts = {name: getattr(after, name) - getattr(before, name) for name in ("step_time", "restore_time", "save_time")}
    return wall, parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=12)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    spec = RevSpec(n_discs=400)
    spec = dataclasses.replace(spec, quasi_static=spec.quasi_static.loading_only())
    rng = np.random.default_rng(0)
    patterns = {
        "homogeneous": (np.tile(INCREMENT, (4, 1, 1)), 2),
        "distinct": (INCREMENT + rng.uniform(-0.3, 0.3, size=(8, 2, 2)) * 1e-4, 3),
    }
    for name, (increments, iterations) in patterns.items():
        results = {capacity: [] for capacity in CAPACITIES}
        for _ in range(args.repeat):
            for capacity in CAPACITIES:
                live.set_capacity(capacity)
                results[capacity].append(one_run(spec, increments, iterations, args.steps))
        live.set_capacity(live.capacity_from_env())
        print(
            f"\n{name}: {len(increments)} points, {iterations} iterates a step, {args.steps} steps, "
            f"median of {args.repeat}"
        )
        base = statistics.median(wall for wall, _ in results[0])
        for capacity, rows in results.items():
            wall = statistics.median(w for w, _ in rows)
            part = {k: statistics.median(p[k] for _, p in rows) for k in rows[0][1]}
            print(
                f"  {capacity:2d} live scenes: wall {wall:6.3f} s ({wall / base:5.1%} of no reuse), stepping "
                f"{part['step_time']:.3f}, restore {part['restore_time']:.3f}, save {part['save_time']:.3f} s, "
                f"overhead {wall / part['step_time']:.3f}"
            )


if __name__ == "__main__":
    main()
