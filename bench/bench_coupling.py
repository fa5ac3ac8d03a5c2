"""Coupling overhead and parallel speed-up, measured in one run (shared machines are noisy).

Prints, for a non-homogeneous set of Gauss points (each its own increment of F) with the paper's
forward-difference tangent (``--tangent secant``: the shipped cases' one) and the default live scenes
(``--live-scenes N``, yade_rev.live):
- overhead = total wall time / time inside YADE's stepping loops, and where the rest goes
  (state restore, state save, messages and Python);
- speed-up of the local process pool from 1 to 2 workers.
Targets (issue 5): overhead under 10 % at 400 discs; speed-up over 1.8 on 2 cores.

    PYTHONPATH=. /usr/bin/python3 bench/bench_coupling.py [--discs 400] [--points 8] [--iterations 3] [--no-relax]
        [--tangent forward|secant] [--live-scenes N]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import time

import numpy as np

from coupling import DemMaterial, DemSettings
from yade_rev import Rev, RevSpec, live


def one_run(spec, n_points, iterations, workers, increments, tangent):
    with DemMaterial(spec, n_points, DemSettings(tangent=tangent), pool="process", workers=workers) as material:
        started = time.perf_counter()
        F = np.tile(np.eye(2), (n_points, 1, 1))
        for step in range(2):
            for iteration in range(iterations):
                material.evaluate(F + (step + 1) * increments * (1 + 0.1 * iteration))
            material.commit()
        wall = time.perf_counter() - started
        return wall, material.stats


def _arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--discs", type=int, default=400)
    parser.add_argument("--points", type=int, default=8)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--strain", type=float, default=1e-4, help="axial strain of the increment")
    parser.add_argument(
        "--steps-per-strain", type=float, default=None, help="QuasiStatic.steps_per_strain (default: the spec's)"
    )
    parser.add_argument(
        "--no-relax", action="store_true", help="no relaxation after an increment (the shipped cases' protocol)"
    )
    parser.add_argument(
        "--tangent",
        choices=("forward", "secant"),
        default="forward",
        help="forward: 5 REV runs per point and evaluation (the paper's); secant: 1 (the shipped cases')",
    )
    parser.add_argument(
        "--live-scenes",
        type=int,
        default=None,
        help=f"YADE scenes a worker keeps live (${live.CAPACITY_ENV}; 0: restore before every run)",
    )
    return parser.parse_args()


def main() -> None:
    args = _arguments()
    logging.basicConfig(level=logging.WARNING)
    if args.live_scenes is not None:
        os.environ[live.CAPACITY_ENV] = str(args.live_scenes)  # the workers read it when they start
    spec = RevSpec(n_discs=args.discs)
    if args.no_relax:
        spec = dataclasses.replace(spec, quasi_static=spec.quasi_static.loading_only())
    if args.steps_per_strain is not None:
        spec = dataclasses.replace(
            spec, quasi_static=dataclasses.replace(spec.quasi_static, steps_per_strain=args.steps_per_strain)
        )
    _ = Rev(spec).reference  # prepare (or load) the sample before timing
    rng = np.random.default_rng(0)
    base = np.array([[0.3, 0.0], [0.0, -1.0]]) * args.strain
    increments = base + rng.uniform(-0.3, 0.3, size=(args.points, 2, 2)) * args.strain
    print(
        f"{args.discs} discs, {args.points} Gauss points (distinct increments of {args.strain:g}), "
        f"{args.iterations} Newton evaluations x 2 steps, {args.tangent} tangent, "
        f"${live.CAPACITY_ENV} = {live.capacity_from_env()} (a store raises 1 to its points + 2 for the trials "
        "it has not saved yet, yade_rev.pending)"
    )
    walls = {}
    for workers in (1, 2):
        wall, stats = one_run(spec, args.points, args.iterations, workers, increments, args.tangent)
        walls[workers] = wall
        total = stats.total
        busy = [w.wall_time for w in stats.per_worker]
        print(f"\n{workers} worker(s): wall {wall:.2f} s, {total.runs} REV runs, {total.dem_steps} DEM steps")
        if workers == 1:
            stepping = total.step_time
            print(
                f"  overhead: wall / YADE stepping = {wall / stepping:.3f}  ({100 * (wall / stepping - 1):.1f} % over)"
            )
            print(
                f"  restore   {total.restore_time:7.2f} s  ({100 * total.restore_time / stepping:5.1f} % of stepping, "
                f"{1e3 * total.restore_time / total.runs:.1f} ms a run)"
            )
            print("    (the parts of one restore: bench/bench_state_check.py)")
            print(f"  save      {total.save_time:7.2f} s  ({100 * total.save_time / stepping:5.1f} %)")
            rest = wall - stepping - total.restore_time - total.save_time
            print(f"  messages, Python, stress reads: {rest:.2f} s ({100 * rest / stepping:.1f} %)")
        else:
            print(f"  per-worker busy time {', '.join(f'{b:.2f} s' for b in busy)}")
    print(f"\nspeed-up 1 -> 2 workers: {walls[1] / walls[2]:.2f} (target > 1.8 on 2 cores)")


if __name__ == "__main__":
    main()
