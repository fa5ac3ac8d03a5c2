"""Benchmark of one YADE REV (not a timed test): prints what an increment and a state switch cost.

For 100, 400 and 1600 discs: preparation, DEM steps/s, one quasi-static increment of 1e-4 and 1e-3
axial strain (default QuasiStatic), save / restore in memory (saveTmp/loadTmp) and to bytes (RevState),
and the share of an increment that state switching (restore + save) costs.

    PYTHONPATH=. /usr/bin/python3 bench/bench_rev.py [N ...]
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from yade_rev import Rev, RevSpec, RevState, omega


def median_time(fn, repeat: int = 5) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench(n: int) -> None:
    rev = Rev(RevSpec(n_discs=n))
    t0 = time.perf_counter()
    ref = rev.reference
    rep = rev.report
    print(
        f"\n== {n} discs: prepared in {time.perf_counter() - t0:.1f} s (from cache: {rep.from_cache}; "
        f"build {rep.wall_time:.1f} s, {rep.steps} steps), porosity {rep.porosity:.3f}, "
        f"coordination {rep.coordination:.2f}, rattlers {rep.rattlers:.1%}, pressure/sigma0 "
        f"{rep.pressure / rev.spec.sigma0:.4f}, isotropy error {rep.isotropy_error:.1e}, "
        f"unbalanced {rep.unbalanced:.1e}, state {ref.nbytes / 1e3:.0f} kB"
    )
    O = omega()
    rev.restore(ref)
    steps = 2000 if n <= 400 else 500
    O.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        O.step()
    print(f"DEM steps/s: {steps / (time.perf_counter() - t0):,.0f}")
    O.saveTmp("bench")
    t_mem_save = median_time(lambda: O.saveTmp("bench"))
    t_mem_load = median_time(lambda: O.loadTmp("bench"))
    t_save = median_time(rev.save)
    t_restore = median_time(lambda: rev.restore(ref))
    data = ref.to_bytes()
    t_tobytes = median_time(ref.to_bytes)
    t_frombytes = median_time(lambda: RevState.from_bytes(data))
    print(
        f"memory saveTmp {t_mem_save * 1e3:.1f} ms, loadTmp {t_mem_load * 1e3:.1f} ms; "
        f"Rev.save (sceneToString) {t_save * 1e3:.1f} ms, "
        f"Rev.restore (stringToScene) {t_restore * 1e3:.1f} ms; "
        f"RevState.to_bytes {t_tobytes * 1e3:.1f} ms, from_bytes {t_frombytes * 1e3:.1f} ms "
        f"({len(data) / 1e3:.0f} kB)"
    )
    for de in (1e-4, 1e-3):
        dF = np.diag([0.0, -de])
        results = [rev.advance(ref, dF)[0] for _ in range(3)]
        r = min(results, key=lambda x: x.wall_time)
        switch = r.restore_time + r.save_time
        trial = min((rev.advance(ref, dF, keep_state=False)[0] for _ in range(3)), key=lambda x: x.wall_time)
        dsyy = (r.cauchy[1, 1] - ref.cauchy[1, 1]) / rev.spec.sigma0
        print(
            f"increment {de:g}: {r.wall_time * 1e3:.1f} ms ({r.dem_steps} + {r.relax_steps} steps, "
            f"stepping {r.step_time * 1e3:.1f} ms, restore {r.restore_time * 1e3:.1f} ms, save "
            f"{r.save_time * 1e3:.1f} ms, unbalanced {r.unbalanced:.1e}); switching share "
            f"{switch / r.wall_time:.1%} (restore only, keep_state=False: "
            f"{trial.restore_time / trial.wall_time:.1%}); dsigma_yy/sigma0 {dsyy:.4f}"
        )


if __name__ == "__main__":
    sizes = [int(a) for a in sys.argv[1:]] or [100, 400, 1600]
    for n in sizes:
        bench(n)
