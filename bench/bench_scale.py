"""Scale benchmark of the MPI pool: wall time of a Newton iteration's REV work and parallel efficiency.

For each mesh size N (Gauss points) and each number W of worker ranks, one ``mpiexec -n W+1`` launch
(rank 0 the FEM side, W ranks the REVs, Open MPI on loopback) times ``DemMaterial.evaluate`` with a
forward tangent (1 + 4 REV runs per Gauss point) on a field of distinct small increments of F, dedupe
off (every point runs), small REVs; a first, untimed evaluation (at rest, no REV run) builds each
rank's YADE scenes. That is the part of a Newton iteration that grows with N; the FEM assembly and
solve on rank 0 take milliseconds at these sizes (bench_fem_assembly.py).

Model: the points are split evenly (owner_of), so with W ranks on C free cores

    T(N, W) = ceil(N / W) * c * max(1, W / C) + t_msg(W),

c the CPU time of one point (measured at the first W), t_msg an exchange's round trip with no work
(measured: "exchange ms"). Efficiency E = T(N, 1) / (W T(N, W)) is then at most min(W, C) / W. Here
C = 2 and other jobs share the cores, so the model is what a quiet machine would give; 4 and 8 ranks
are oversubscribed and measure the pool's overhead, not a speed-up. "cores used": the worker ranks'
CPU time (from /proc) over the wall time, what the machine actually gave them; "CPU ms / point":
constant when the pool adds no work; "balance": mean over max busy time of the ranks; "load": the
1-minute load average at launch.

    PYTHONPATH=. /usr/bin/python3 bench/bench_scale.py [--sizes 64 256 1024] [--ranks 1 2 4 8]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _worker_cpu() -> float:
    """CPU seconds (user + system) used so far by the other ranks of this launch, read from /proc (a local
    launch: mpiexec started every rank, so they are this process's siblings)."""
    total = 0
    for entry in Path("/proc").iterdir():
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if entry.name.isdigit() and int(fields[1]) == os.getppid() and int(entry.name) != os.getpid():
            total += int(fields[11]) + int(fields[12])  # utime, stime in clock ticks
    return total / os.sysconf("SC_CLK_TCK")


def child(n_points: int, n_discs: int, iterations: int) -> None:
    """One launch: rank 0 times the evaluations and prints a RESULT line; the other ranks serve."""
    from coupling import DemMaterial, DemSettings, mpi
    from yade_rev import RevSpec

    if not mpi.start():
        return
    pool = mpi.MpiPool()
    rng = np.random.default_rng(7)
    quantum = 2.0**-40
    with DemMaterial(RevSpec(n_discs=n_discs, seed=5), n_points, DemSettings(dedupe=False), pool=pool) as material:
        # Untimed: the elastic tangent at rest restores every point's state once (no REV run), which
        # builds each rank's YADE scene; the first restore costs seconds.
        material.evaluate(np.tile(np.eye(2), (n_points, 1, 1)), tangent=True)
        walls, busy, cpu = [], np.zeros(pool.n_workers), 0.0
        for _ in range(iterations):
            # distinct per point and per iteration, so neither dedupe nor the trial cache saves a run
            dF = np.round(rng.uniform(-1e-4, 1e-4, (n_points, 2, 2)) / quantum) * quantum
            before, cpu_before = pool.busy.copy(), _worker_cpu()
            started = time.perf_counter()
            material.evaluate(np.eye(2) + dF, tangent=True)
            walls.append(time.perf_counter() - started)
            busy += pool.busy - before
            cpu += _worker_cpu() - cpu_before
            material.revert()
        runs = material.stats.total.runs
        started = time.perf_counter()
        for _ in range(20):  # a round trip to every rank with no work: the pool's own latency
            pool.revert()
        exchange = (time.perf_counter() - started) / 20
    print(
        "RESULT " + json.dumps({"walls": walls, "busy": busy.tolist(), "runs": runs, "cpu": cpu, "exchange": exchange}),
        flush=True,
    )


def launch(n_points: int, n_workers: int, n_discs: int, iterations: int) -> dict:
    from coupling.mpi import loopback_env, mpiexec_command

    argv = [str(Path(__file__).resolve()), "--child", str(n_points), "--discs", str(n_discs)]
    command = mpiexec_command(n_workers + 1, [*argv, "--iterations", str(iterations)])
    env = loopback_env(
        {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    )
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=7200)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    if done.returncode != 0 or not lines:
        raise SystemExit(f"bench_scale: N={n_points} W={n_workers} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(lines[-1].removeprefix("RESULT "))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 256, 1024], help="Gauss points")
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 4, 8], help="worker ranks (W)")
    parser.add_argument("--discs", type=int, default=50, help="discs per REV")
    parser.add_argument("--iterations", type=int, default=2, help="timed evaluations per launch")
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(args.child, args.discs, args.iterations)
        return
    cores = os.cpu_count() or 1
    print(f"MPI scale: {args.discs}-disc REVs, forward tangent (5 REV runs per point), dedupe off, {cores} cores")
    print(
        "| Gauss points | worker ranks | s / iteration | speed-up | efficiency | model s | balance "
        "| cores used | CPU ms / point | exchange ms | load |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n_points in args.sizes:
        base = None
        for n_workers in args.ranks:
            load = os.getloadavg()[0]
            result = launch(n_points, n_workers, args.discs, args.iterations)
            wall = float(np.median(result["walls"]))
            cpu = result["cpu"] / len(result["walls"])  # worker ranks' CPU seconds per iteration
            base = base or (wall, n_workers, cpu / n_points)
            model = math.ceil(n_points / n_workers) * base[2] * max(1.0, n_workers / cores) + result["exchange"]
            speedup = base[0] / wall
            efficiency = speedup * base[1] / n_workers
            busy = np.asarray(result["busy"])
            balance = busy.mean() / busy.max() if busy.max() > 0 else math.nan
            print(
                f"| {n_points} | {n_workers} | {wall:.2f} | {speedup:.2f} | {100 * efficiency:.0f} % "
                f"| {model:.2f} | {100 * balance:.0f} % | {cpu / wall:.2f} | {1000 * cpu / n_points:.0f} "
                f"| {1000 * result['exchange']:.1f} | {load:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
