"""How far apart two direct DEMs of one undrained sample are when only their loading protocol differs.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/undrained_protocol.py [--seeds 0 2 3 4] [--strain 0.03]
        [--runs RUN_FOLDER ...] [--twins]

For each seed, the shipped undrained case's direct DEM is run twice to ``--strain`` in records of 1e-3:
loaded continuously (the reference of the case) and with one DEM step at rest after each record (what
every FEM x DEM increment does: it ends with one step at velGrad 0). Their deviation, per record the
relative Frobenius norm of the stress difference, is the sample's own sensitivity to its protocol: the
scale below which a FEM x DEM deviation from its direct DEM says nothing about the coupling. For each run
folder given, the same statistics of the FEM x DEM against its direct DEM (cases.results.deviation), and
with ``--twins`` against its paused twin too: the direct DEM of the run's own sample and strain with the
step at rest after each record, the FEM x DEM's protocol (one more direct DEM per folder).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

from cases import direct
from cases.config import load_case
from cases.figures import curves_of, read_folder_run, run_case_of
from cases.results import Curve, deviation, direct_curve


def summary(rel: np.ndarray, eps: np.ndarray) -> str:
    """Max of the per-record deviation to 1, 2 and 3 % axial strain and its median to 3 % (percent)."""
    parts = [f"max to {s:.0%} {100 * rel[eps <= s + 1e-9].max():5.2f} %" for s in (0.01, 0.02, 0.03)]
    return ", ".join(parts) + f", median to 3% {100 * np.median(rel[1:][eps[1:] <= 0.03 + 1e-9]):.2f} %"


def direct_against_itself(seed: int, strain: float) -> str:
    import yade_rev
    from yade_rev import direct as yade_direct

    case = load_case("biaxial-undrained")
    rev = yade_rev.Rev(dataclasses.replace(case.rev_spec, seed=seed))
    n_records = round(strain / 1e-3)
    stress = {}
    for paused in (False, True):
        path = yade_direct.run_path(rev, "undrained", strain, n_records, shear=case.direct.shear, relax=paused)
        stress[paused] = np.asarray(path.cauchy)
        eps = np.asarray(path.axial_strain)
    rel = np.linalg.norm(stress[True] - stress[False], axis=(1, 2)) / np.linalg.norm(stress[False], axis=(1, 2))
    return f"seed {seed}: direct DEM paused vs continuous: {summary(rel, eps)}"


def paused_twin(case) -> Curve:
    """The case's direct DEM paused one step after each of its load steps' records: what the report makes as
    the relaxed twin (cases.report), here of a run that does not relax (one step at rest, no relaxation)."""
    twin = dataclasses.replace(
        case, direct=dataclasses.replace(case.direct, relax=True, n_records=case.loading.n_steps)
    )
    with tempfile.TemporaryDirectory() as folder:
        path = direct.save(direct.run(twin), Path(folder), direct.TWIN_FILE)
        return direct_curve(path, case.sigma0, "paused twin")


def fem_against_direct(folder: Path, twins: bool = False) -> list[str]:
    """The FEM x DEM of ``folder`` against its direct DEM and, with ``twins``, against its paused twin."""
    case = run_case_of(folder)
    curves = curves_of(folder, case, run=read_folder_run(folder))
    found = deviation(curves["fem"], curves["direct"])
    lines = [f"{folder}: FEM x DEM vs its direct DEM: {summary(found['per_record'], curves['fem'].eps_a)}"]
    if twins:
        found = deviation(curves["fem"], paused_twin(case))
        lines.append(f"{folder}: FEM x DEM vs its paused twin: {summary(found['per_record'], curves['fem'].eps_a)}")
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="*", default=[0])
    parser.add_argument("--strain", type=float, default=0.03)
    parser.add_argument("--runs", type=Path, nargs="*", default=[])
    parser.add_argument("--twins", action="store_true", help="also each run against its paused twin")
    args = parser.parse_args(argv)
    for seed in args.seeds:
        print(direct_against_itself(seed, args.strain), flush=True)
    for folder in args.runs:
        for line in fem_against_direct(folder, args.twins):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
