"""The solver preset on a matrix of problems no case file is tuned for: does it carry them, at what cost.

Each problem is a shipped case with overrides of its physics, mesh or loading only (never of the solver:
the numerics are the solver preset's, ``solver.preset``). Each runs as a user runs it, ``python3 -m cases run``
(2 workers, no direct DEM, no figures), within its own time budget, and the bench prints per problem: how far
it got, its committed steps, REV runs per Gauss point and committed step, the worst committed residual, the
steps committed above the tolerance, and the wall time. Run it before changing a default of the preset.

    PYTHONPATH=. /usr/bin/python3 bench/bench_matrix.py                 # the quick tier (about 30 min)
    PYTHONPATH=. /usr/bin/python3 bench/bench_matrix.py --tier full     # paper sizes and fine meshes (hours)
    PYTHONPATH=. /usr/bin/python3 bench/bench_matrix.py --only rough-4pct --set solver.preset=strict

Results go to --out (default runs/bench-matrix): one run folder per problem and matrix.md / matrix.csv.
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cases.api import read_folder

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Problem:
    """One problem of the matrix: a shipped case, its case preset, overrides (physics, mesh, loading) and
    the wall-time budget [s] within which it should complete on 2 cores."""

    label: str
    case: str
    preset: str | None
    overrides: tuple[str, ...]
    budget: float
    tier: str = "quick"


ROUGH_4 = ("loading.axial_strain=0.04", "loading.n_steps=20")
MATRIX = (
    Problem("rough", "biaxial-drained-rough", "quick", (), 300),
    Problem("rough-seed1", "biaxial-drained-rough", "quick", ("rev.seed=1",), 300),
    Problem("rough-4pct", "biaxial-drained-rough", "quick", ROUGH_4, 900),
    Problem("rough-tall-2x4", "biaxial-drained-rough", "quick", ("mesh.height=2.0", "mesh.ny=4"), 600),
    Problem("rough-mu0.3", "biaxial-drained-rough", "quick", ("rev.friction=0.3",), 300),
    Problem("rough-mu0.7", "biaxial-drained-rough", "quick", ("rev.friction=0.7",), 300),
    Problem("localising-2x4", "biaxial-drained-localising", "quick", (), 300),
    Problem("footing", "footing", "quick", (), 600),
    Problem("wall", "retaining-wall", "quick", (), 600),
    Problem("lubricated", "biaxial-drained-lubricated", "quick", (), 120),
    Problem("undrained", "biaxial-undrained", "quick", (), 120),
    Problem("oedometer", "oedometer", "quick", (), 120),
    Problem("rough-1x1", "biaxial-drained-rough", "quick", ("mesh.nx=1", "mesh.ny=1", *ROUGH_4), 900, "full"),
    Problem("rough-4x4", "biaxial-drained-rough", "quick", ("mesh.nx=4", "mesh.ny=4", *ROUGH_4), 3600, "full"),
    Problem("rough-800", "biaxial-drained-rough", "quick", ("rev.n_discs=800",), 3600, "full"),
    Problem("paper-oedometer", "oedometer", None, (), 300, "full"),
    Problem("paper-lubricated", "biaxial-drained-lubricated", None, (), 600, "full"),
    Problem("paper-undrained", "biaxial-undrained", None, (), 600, "full"),
    Problem("paper-rough", "biaxial-drained-rough", None, (), 3600, "full"),
    Problem("localising-coarse", "biaxial-drained-localising", "coarse", (), 7200, "full"),
    Problem("localising-medium", "biaxial-drained-localising", "medium", (), 14400, "full"),
    Problem("localising-fine", "biaxial-drained-localising", None, (), 28800, "full"),
)
COLUMNS = (
    "problem", "status", "reached", "steps", "runs/gp/step", "worst residual", "above tol", "wall (s)", "budget (s)",
)  # fmt: skip


def run_problem(problem: Problem, out: Path, extra: list[str], workers: int) -> dict:
    """Run one problem into out/LABEL (replacing an earlier one) and read back what the matrix prints."""
    folder = out / problem.label
    command = [sys.executable, "-m", "cases", "run", problem.case, "--out", str(folder), "--force", "--no-direct"]
    command += ["--workers", str(workers)] + (["--preset", problem.preset] if problem.preset else [])
    for override in (*problem.overrides, *extra, "output.field_strains=[]"):
        command += ["--set", override]
    shutil.rmtree(folder.with_name(folder.name + ".partial"), ignore_errors=True)  # an earlier one over budget
    started = time.perf_counter()
    # Its own process group: over budget, the run and its worker processes stop together.
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)  # fmt: skip
    try:
        _, stderr = process.communicate(timeout=problem.budget)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        return {"problem": problem.label, "status": "over budget", "wall (s)": time.perf_counter() - started,
                "budget (s)": problem.budget}  # fmt: skip
    wall = time.perf_counter() - started
    if process.returncode not in (0, 3):
        tail = (stderr.strip().splitlines() or ["?"])[-1]
        return {"problem": problem.label, "status": f"failed: {tail}", "wall (s)": wall, "budget (s)": problem.budget}
    return {**measured(folder), "problem": problem.label, "wall (s)": wall, "budget (s)": problem.budget}


def measured(folder: Path) -> dict:
    """A run folder's status, load factor reached, committed steps, REV runs per Gauss point and committed
    step, worst committed residual and steps above the tolerance."""
    found = read_folder(folder)
    run, case = found.run, found.case
    steps = run.n_records - 1
    n_gp = found.mesh().n_gauss_points
    residual = run.column("residual")[1:]
    return {
        "status": run.status,
        "reached": float(run.column("load_factor")[-1]),
        "steps": steps,
        "runs/gp/step": float(np.nansum(run.column("rev_runs"))) / max(n_gp * steps, 1),
        "worst residual": float(np.nanmax(residual)) if steps else float("nan"),
        "above tol": int(np.sum(residual > case.newton.residual_tolerance)),
    }


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    return "" if value is None else str(value)


def table(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + " --- |" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cell(row.get(c)) for c in COLUMNS) + " |" for row in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tier", choices=("quick", "full", "all"), default="quick")
    parser.add_argument("--only", action="append", default=[], help="a problem's label (repeatable)")
    parser.add_argument("--set", action="append", default=[], help="an override for every problem (KEY=VALUE)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "bench-matrix")
    args = parser.parse_args(argv)
    known = {p.label for p in MATRIX}
    unknown = sorted(set(args.only) - known)
    if unknown:
        parser.error(f"unknown problem(s) {unknown}: expected some of {sorted(known)}")
    chosen = [p for p in MATRIX if (p.label in args.only if args.only else args.tier in ("all", p.tier))]
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for problem in chosen:
        print(f"{problem.label}: {problem.case} {problem.preset or ''} {' '.join(problem.overrides)}", flush=True)
        rows.append(run_problem(problem, args.out, args.set, args.workers))
        print("  " + ", ".join(f"{k} {_cell(v)}" for k, v in rows[-1].items() if k != "problem"), flush=True)
    text = table(rows)
    print(text)
    (args.out / "matrix.md").write_text(text + "\n")
    with open(args.out / "matrix.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows([{c: row.get(c) for c in COLUMNS} for row in rows])
    complete = all(row.get("status") == "complete" for row in rows)
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
