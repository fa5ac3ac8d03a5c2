"""What a homogeneous FEM x DEM test costs against its own direct DEM, measured in one run.

For each homogeneous paper case (oedometer, drained lubricated, undrained) this runs the shipped case
through the CLI (``python3 -m cases run NAME``), which also runs its direct DEM on the same sample at the
same quasi-static rate, and prints wall(FEM x DEM) / wall(direct DEM), the REV runs per step and the
deviation from the direct DEM up to its peak. The limit of a homogeneous test is about one REV run per
Newton iterate; issue 16 asks for a ratio of at most 5.

    PYTHONPATH=. /usr/bin/python3 bench/bench_homogeneous.py [--preset quick] [--out runs/bench-homogeneous]
        [--cases oedometer ...] [--set KEY=VALUE ...]

Finished run folders under --out are reused (delete them to measure again).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = ("oedometer", "biaxial-drained-lubricated", "biaxial-undrained")


def run(name: str, out: Path, preset: str | None, overrides: list[str]) -> Path:
    """The case's finished run folder (run now unless it is already there)."""
    folder = out / name
    if not (folder / "run.h5").is_file():
        args = [sys.executable, "-m", "cases", "run", name, "--out", str(folder)]
        args += ["--preset", preset] if preset else []
        args += [a for o in overrides for a in ("--set", o)]
        out.mkdir(parents=True, exist_ok=True)
        with open(out / f"{name}.log", "w") as log:
            code = subprocess.call(args, cwd=ROOT, stdout=log, stderr=log)
        if code != 0:
            raise SystemExit(f"bench_homogeneous: {name} exited {code} (see {out / f'{name}.log'})")
    return folder


def measure(folder: Path) -> dict:
    """Wall times, REV runs and the deviation from the direct DEM of one run folder."""
    from cases.figures import curves_of, read_folder_run, run_case_of
    from cases.results import deviation

    case = run_case_of(folder)
    data = read_folder_run(folder)
    curves = curves_of(folder, case, run=data)
    steps = data.n_records - 1
    return {
        "status": data.status,
        "steps": steps,
        "wall": float(np.sum(data.column("wall_time"))),
        "direct": float(curves["direct"].extra.get("wall_time", np.nan)),
        "runs": int(np.sum(data.column("rev_runs"))),
        "shared": int(np.sum(data.column("saved_runs"))),
        "iterations": int(np.sum(data.column("iterations"))),
        "deviation": deviation(curves["fem"], curves["direct"])["max_before_peak"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "bench-homogeneous")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    print(f"{'case':28s} {'status':9s} {'steps':>5s} {'FExDEM s':>9s} {'direct s':>9s} {'ratio':>6s} "
          f"{'REV runs/step':>13s} {'Newton/step':>11s} {'deviation':>9s}")  # fmt: skip
    for name in args.cases:
        m = measure(run(name, args.out, args.preset, args.overrides))
        print(
            f"{name:28s} {m['status']:9s} {m['steps']:5d} {m['wall']:9.1f} {m['direct']:9.1f} "
            f"{m['wall'] / m['direct']:6.1f} {m['runs'] / max(m['steps'], 1):13.1f} "
            f"{m['iterations'] / max(m['steps'], 1):11.1f} {100 * m['deviation']:8.2f}%"
        )
    print("target (issue 16): ratio <= 5 at paper size, deviation within 2 % up to the peak")


if __name__ == "__main__":
    main()
