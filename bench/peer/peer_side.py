"""Run the peer (YADE's FEMxDEM, msFEM2D + escript) on the drained biaxial test; one JSON file out.

Started by bench/peer/run.py as ``python3 -m bench.peer.peer_side JOB.json`` in a child process whose
environment is :func:`bench.peer.adapter.escript_env` and whose working directory holds the packing
``0.yade.gz`` (our REV's reference sample, exported by bench/peer/packing.py). The driver mirrors the
peer's own example (``examples/FEMxDEM/biaxialSmooth.py``): a 2 x 2 finley Rectangle of order 2 (8-node
elements, 4 Gauss points each: 16), boundary masks built once on the reference mesh, a Dirichlet
increment of the platen per step, ``MultiScale.solve``; the peer's tolerance (rtol 1e-2 on |du| / |u|).

- ``lubricated``: the peer's biaxialSmooth conditions: top and bottom u_y prescribed, u_x free but at the
  bottom centre node, the lateral pressure on both sides (the peer has no periodic constraint).
- ``rough``: our quarter: u_y = 0 at the bottom, u_x = 0 at the right (symmetry), the pressure on the left,
  u_x = 0 and u_y prescribed on the top platen.

Stresses are the peer's (utils.getStress, per volume of the cell); the output multiplies them by the
cell depth Lz to give ours (force per length).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
import time
from pathlib import Path

CONVERGED = re.compile(r"Convergence reached after (\d+) iteration\(s\)! Relative error: (\S+)")
NOT_YET = re.compile(r"Not converged after (\d+) iteration\(s\)! Relative error: (\S+)")


def boundary_conditions(esc, domain, kind: str, width: float, height: float, traction: float, dv: float):
    """(f, mask, value) of the peer's initialize(): Neumann traction, Dirichlet mask and increment."""
    x = domain.getX()
    bx = esc.FunctionOnBoundary(domain).getX()
    bottom, top = esc.whereZero(x[1]), esc.whereZero(x[1] - height)
    if kind == "lubricated":
        centre = bottom * esc.whereZero(x[0] - 0.5 * width)
        mask = bottom * [0, 1] + top * [0, 1] + centre * [1, 1]
        value = top * [0, dv]
        f = esc.whereZero(bx[0]) * [traction, 0] + esc.whereZero(bx[0] - width) * [-traction, 0]
    elif kind == "rough":
        right = esc.whereZero(x[0] - width)
        mask = bottom * [0, 1] + right * [1, 0] + top * [1, 1]
        value = top * [0, dv]
        f = esc.whereZero(bx[0]) * [traction, 0]
    else:
        raise ValueError(f"kind = {kind!r}: expected 'lubricated' or 'rough'")
    return f, mask, value


def mean_stress(esc, problem) -> tuple[list, float]:
    """Volume average of the peer's Gauss-point stress on its current mesh, and the spread over points."""
    import numpy as np

    stress = problem.getCurrentStress()
    fs = esc.Function(problem.getDomain())
    volume = esc.integrate(esc.Scalar(1.0, fs))
    mean = np.asarray(esc.integrate(stress)) / volume
    points = np.asarray(stress.toListOfTuples(), dtype=float).reshape(-1, 2, 2)
    spread = float(np.max(np.abs(points - points.mean(axis=0))))
    return mean.tolist(), spread


def step_record(
    esc, problem, step: int, eps_a: float, wall: float, text: str, before: dict, after: dict, lz: float
) -> dict:
    """One converged step of the peer: its iterations (parsed from its verbose prints), the pool's counts
    over the step, and the volume-averaged stress in our units (times lz)."""
    import numpy as np

    done = CONVERGED.findall(text)
    errors = [float(e) for _, e in NOT_YET.findall(text)] + [float(e) for _, e in done]
    mean, spread = mean_stress(esc, problem)
    return {
        "step": step,
        "eps_a": eps_a,
        "wall_time": wall,
        "iterations": int(done[-1][0]) if done else -1,
        "errors": errors[1:],  # the first is the peer's placeholder 1.0 before any iterate
        "converged": bool(done) and float(done[-1][1]) < problem.getRelTolerance(),
        "rev_runs": after["rev_runs"] - before["rev_runs"],
        "dem_steps": after["dem_steps"] - before["dem_steps"],
        "shear_calls": after["shear_calls"] - before["shear_calls"],
        "worker_time": {k: v - before["worker_time"].get(k, 0.0) for k, v in after["worker_time"].items()},
        "map_time": {k: v - before["map_time"].get(k, 0.0) for k, v in after["map_time"].items()},
        "cauchy": (lz * np.asarray(mean)).tolist(),
        "spread": lz * spread,
    }


def run(job: dict) -> dict:
    """Run the job (see run.py: kind, n_steps, strain_per_step, workers, width, height, sigma, lz, elements)."""
    import esys.escript as esc
    import numpy as np
    from esys.finley import Rectangle

    from bench.peer import adapter

    t_start = time.perf_counter()
    width, height, lz = float(job["width"]), float(job["height"]), float(job["lz"])
    n = int(job.get("elements", 2))  # per side; 2 x 2 is the benchmark, 1 x 1 the smoke test
    domain = Rectangle(l0=width, l1=height, n0=n, n1=n, order=2, integrationOrder=2)
    n_gauss = esc.Function(domain).getX().getNumberOfDataPoints()
    problem, pool = adapter.make_multiscale(domain, n_gauss, int(job["workers"]))
    setup = time.perf_counter() - t_start
    f, mask, value = boundary_conditions(
        esc, domain, job["kind"], width, height, float(job["sigma"]) / lz, -float(job["strain_per_step"]) * height
    )
    mean, spread = mean_stress(esc, problem)
    steps = [{"step": 0, "eps_a": 0.0, "cauchy": (lz * np.asarray(mean)).tolist(), "spread": spread}]
    status, message = "complete", ""
    for step in range(1, int(job["n_steps"]) + 1):
        before = pool.snapshot()
        out = io.StringIO()
        t0 = time.perf_counter()
        try:
            problem.initialize(f=f, specified_u_mask=mask, specified_u_val=value)
            with contextlib.redirect_stdout(out):
                problem.solve(iter_max=int(job.get("iter_max", 100)))
        except Exception as error:  # the peer raises whatever YADE or escript raise: record it and stop
            status, message = "stopped", f"step {step}: {type(error).__name__}: {error}"
            break
        wall = time.perf_counter() - t0
        steps.append(
            step_record(
                esc,
                problem,
                step,
                step * float(job["strain_per_step"]),
                wall,
                out.getvalue(),
                before,
                pool.snapshot(),
                lz,
            )
        )
        _write(job, _result("running", f"killed after step {step}", setup, n_gauss, pool, steps))
        print(
            f"peer {job['kind']} step {step}: {wall:.1f} s, Newton {steps[-1]['iterations']}, "
            f"REV runs {steps[-1]['rev_runs']}, DEM steps {steps[-1]['dem_steps']}",
            file=sys.stderr,
            flush=True,
        )
    problem.exitSimulation()
    return _result(status, message, setup, n_gauss, pool, steps)


def _result(status: str, message: str, setup: float, n_gauss: int, pool, steps: list) -> dict:
    return {
        "status": status,
        "message": message,
        "setup_time": setup,
        "n_gauss": n_gauss,
        "unknown_inputs": pool.unknown_inputs,
        "steps": steps,
    }


def _write(job: dict, result: dict) -> None:
    """The result file, rewritten after every step (a run killed at its timeout keeps its steps)."""
    path = Path(job["result"])
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(path)


def main(argv: list[str]) -> int:
    job = json.loads(Path(argv[0]).read_text())
    _write(job, run(job))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
