"""Benchmark of the native DEM against YADE (not a timed test): steps per second in one run.

For 100, 400 and 1600 discs (YADE's prepared samples, cached), both engines from the same consolidated
sample under the same small compression: YADE steps/s; native Gear steps/s (dt = timestep / SUBSTEPS)
and native REV steps/s (one REV step = SUBSTEPS native steps, the same physical time as a YADE step);
the ratio YADE / native per REV step. Also one quasi-static increment of 1e-4 on each engine.

    OMP_NUM_THREADS=1 PYTHONPATH=. /usr/bin/python3 bench/bench_native.py [N ...]
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

from yade_rev import RevSpec, make_rev, omega, scene
from yade_rev.factory import yade_reference_sample
from yade_rev.native import NativeDem
from yade_rev.native.rev import SUBSTEPS, contact_model


def yade_steps_per_second(rev, steps: int, L: np.ndarray) -> float:
    rev.restore(rev.reference)
    O = omega()
    scene.set_velgrad(L)
    O.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        O.step()
    rate = steps / (time.perf_counter() - t0)
    scene.set_velgrad(np.zeros((2, 2)))
    return rate


def native_steps_per_second(spec: RevSpec, steps: int, L: np.ndarray) -> tuple[float, int]:
    sample = yade_reference_sample(spec)
    dem = NativeDem(sample, contact_model(spec), track_energy=False)
    dem.step(L)
    t0 = time.perf_counter()
    for _ in range(steps):
        dem.step(L)
    return steps / (time.perf_counter() - t0), dem.rebuilds


def bench(n: int) -> tuple[float, float]:
    spec = RevSpec(n_discs=n)
    yade = make_rev(spec)
    t0 = time.perf_counter()
    _ = yade.reference
    prepared = time.perf_counter() - t0
    native = make_rev(dataclasses.replace(spec, engine="native"))
    _ = native.reference
    L = np.diag([0.0, -1e-3 / (1000 * spec.timestep)])  # 1e-3 strain per 1000 REV steps
    steps = 4000 if n <= 400 else 1000
    y_rate = yade_steps_per_second(yade, steps, L)
    n_rate, rebuilds = native_steps_per_second(spec, steps * SUBSTEPS, L)
    rev_rate = n_rate / SUBSTEPS
    dF = np.diag([0.0, -1e-4])
    t0 = time.perf_counter()
    yade.advance(yade.reference, dF, keep_state=False)
    t_y = time.perf_counter() - t0
    t0 = time.perf_counter()
    native.advance(native.reference, dF, keep_state=False)
    t_n = time.perf_counter() - t0
    print(
        f"{n:5d} discs (YADE sample ready in {prepared:.1f} s): YADE {y_rate:9,.0f} steps/s | native "
        f"{n_rate:9,.0f} Gear steps/s = {rev_rate:8,.0f} REV steps/s ({rebuilds} neighbour builds) | "
        f"YADE / native per REV step {y_rate / rev_rate:5.1f} x | one 1e-4 increment: YADE {t_y:.2f} s, "
        f"native {t_n:.2f} s ({t_n / t_y:.1f} x)",
        flush=True,
    )
    return y_rate, rev_rate


def main(sizes: list[int]) -> None:
    print(f"native: {SUBSTEPS} Gear steps of timestep / {SUBSTEPS} per REV step; YADE: 1 thread")
    rows = [(n, *bench(n)) for n in sizes]
    base = rows[0]
    for n, y, r in rows[1:]:
        print(
            f"cost per disc-step from {base[0]} to {n} discs: YADE x {base[1] * base[0] / (y * n):.2f}, "
            f"native x {base[2] * base[0] / (r * n):.2f}"
        )


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [100, 400, 1600])
