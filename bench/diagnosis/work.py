"""The work a run's stabilised steps took out, against the run's own work, step by step.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/work.py RUN_FOLDER [--around 5]

A stabilised step (fem.NewtonSettings.stabilisation) converges with springs that tie the free DOFs to their
committed values; their work (run.h5 ``stabilising_work``) is energy the solve held back from the specimen.
This recomputes every step's work f_int . du from the saved fields (f_int assembled from each record's P,
du its displacement increment), so that a run branched from an older file (NaN in ``work`` before the
branch) is measured over all of its steps, checks it against the recorded ``work`` where there is one, and
prints the stabilised steps with the steps around them and the springs' share of the run's work (summed
|f_int . du|). Results: bench/diagnosis/README.md, section 28.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from cases.build import make_mesh
from cases.figures import run_case_of
from cases.results import stabilised_steps
from coupling.runfile import read_run
from fem.assembly import Assembler


def step_work(folder: Path) -> tuple[np.ndarray, object]:
    """(n_records,) the work f_int . du of each record's step from the fields (0 for row 0), and the run."""
    run = read_run(folder / "run.h5", checkpoint=False)
    assembler = Assembler(make_mesh(run_case_of(folder)))
    u, P = run.fields["u"], run.fields["P"]
    work = np.zeros(len(u))
    for k in range(1, len(u)):
        f_int = assembler.internal_force(P[k])
        work[k] = float(np.dot(f_int, (u[k] - u[k - 1]).reshape(-1)))
    return work, run


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--around", type=int, default=5, help="steps shown after each stabilised one")
    args = parser.parse_args(argv)
    work, run = step_work(args.folder)
    recorded = run.column("work")
    known = np.isfinite(recorded) & (np.arange(len(work)) > 0)
    if known.any():
        gap = np.abs(work[known] - recorded[known]).max() / np.abs(recorded[known]).max()
        print(f"work recomputed from the fields against run.h5's own, where it has one: largest gap {gap:.1e}")
    force = np.nan_to_num(run.column("stabilising"))
    springs = np.nan_to_num(run.column("stabilising_work"))
    lam = run.column("load_factor")
    shown = set()
    for k in np.nonzero(force > 0)[0]:
        shown.update(range(k - 1, min(k + args.around + 1, len(work))))
    print(" step   lam      stabilising  springs' work  step work")
    for k in sorted(shown):
        print(f"{k:5d}  {lam[k]:.4f}  {force[k]:11.3g}  {springs[k]:13.3g}  {work[k]:9.3g}")
    numbers = stabilised_steps(run, work)
    print(
        f"{numbers.get('stabilised', 0)} stabilised step(s); the springs' work {springs.sum():.4g} against the "
        f"run's {np.abs(work[1:]).sum():.4g} (sum of |f_int . du| over {len(work) - 1} steps): "
        f"{100 * numbers.get('stabilising_work_share', 0.0):.2f} %"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
