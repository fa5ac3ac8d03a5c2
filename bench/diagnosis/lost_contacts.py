"""Which Gauss points' REVs lost their stress, and when: a run's REVs that no longer carry load.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/lost_contacts.py RUN_FOLDER [--below 0.05] [--modes GP ...]

A REV whose discs no longer touch (a sample dilated past what its contacts can follow) has P = 0 and no
stiffness: a Gauss point the FEM cannot push back, whatever Newton does. From run.h5's fields this prints,
for every point whose largest |P| entry fell below ``--below`` x sigma0 at a record, the first such record
(step and load factor), its F, det F and void ratio then and at the last record, and per record how many
points were below (bench/diagnosis/README.md, section 15). ``--modes GP ...``: how many zero-energy modes
the case's mesh has when those points carry no stiffness and every other one an isotropic one, with the
case's fixed and platen components held (are dead points a mechanism of the mesh?).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from cases.build import make_mesh
from cases.figures import run_case_of
from coupling.runfile import read_run
from fem.assembly import Assembler
from fem.materials import SaintVenantKirchhoff


def zero_modes(case, dead: list[int]) -> tuple[int, int]:
    """Zero eigenvalues (below 1e-10 of the largest) of the case's stiffness with the points ``dead``
    without stiffness and an isotropic one (lambda = mu = 1) elsewhere; and the number of free dofs."""
    mesh = make_mesh(case)
    assembler = Assembler(mesh)
    identity = np.repeat(np.eye(2)[None], assembler.weights.size, axis=0)
    _, A = SaintVenantKirchhoff(lam=1.0, mu=1.0).evaluate(identity)  # the isotropic stiffness at F = I
    A[list(dead)] = 0.0
    held = set()
    for boundary in case.boundary:
        components = (boundary.fix or "") + (boundary.platen or "")
        for node in mesh.node_set(boundary.set):
            held |= {2 * int(node) + "xy".index(c) for c in components}
    free = np.array(sorted(set(range(assembler.n_dofs)) - held))
    K = assembler.stiffness(A).toarray()[np.ix_(free, free)]
    eigenvalues = np.linalg.eigvalsh(K)
    return int(np.sum(eigenvalues < 1e-10 * eigenvalues.max())), len(free)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--below", type=float, default=0.05, help="fraction of sigma0 (default 0.05)")
    parser.add_argument("--modes", type=int, nargs="*", metavar="GP", help="count zero-energy modes, these dead")
    args = parser.parse_args(argv)
    case = run_case_of(args.folder)
    if args.modes is not None:
        n_zero, n_free = zero_modes(case, args.modes)
        print(f"{args.folder}: GPs {args.modes} without stiffness: {n_zero} zero-energy modes of {n_free} free dofs")
        return 0
    run = read_run(args.folder / "run.h5", checkpoint=False)
    sigma0 = case.rev_spec.sigma0
    size = np.abs(run.P).max(axis=(2, 3)) / sigma0  # (n_records, n_gp)
    load = np.asarray(run.column("load_factor"))
    F, void_ratio = run.F, run.void_ratio
    lost = size < args.below
    print(f"{args.folder}: {run.n_records - 1} steps, status {run.status}; |P| < {args.below} sigma0:")
    for gp in np.flatnonzero(lost.any(axis=0)):
        first = int(np.argmax(lost[:, gp]))
        print(
            f"  GP {gp:3d} from step {first} (load {load[first]:.4f}): F {np.round(F[first, gp], 4).tolist()}, "
            f"det F {np.linalg.det(F[first, gp]):.4f}, e {void_ratio[first, gp]:.3f} (start {void_ratio[1, gp]:.3f}); "
            f"last: det F {np.linalg.det(F[-1, gp]):.4f}, e {void_ratio[-1, gp]:.3f}, |P| {size[-1, gp]:.3f} sigma0"
        )
    counts = lost.sum(axis=1)
    changes = [0] + [k for k in range(1, len(counts)) if counts[k] != counts[k - 1]]
    print("points below, from step: " + ", ".join(f"{counts[k]} from {k}" for k in changes))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
