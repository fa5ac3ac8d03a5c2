"""How far a committed REV state's stress moves when it is merely run on: the "zero increment" jump.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/drift.py RUN_FOLDER [--steps 1,10,100,300] [--only 5,10]
        [--tangent] [--trust-states]

Without relaxation (the shipped cases) a committed state is a dynamic one: its discs still move. The
material answers a zero increment with the committed P itself (no run, coupling.store), but any non-zero
increment, however small, runs at least ``min_steps`` loading steps, over which the state goes on moving.
For every Gauss point of the run's checkpoint this reruns the committed state with dF = 0 for each number
of steps and prints |P(n) - P_committed| (largest entry) relative to |P_committed|, and the unbalanced force
ratio after the last run: a point whose stress drifts by more than Newton's tolerance over min_steps
cannot be balanced to that tolerance by any correction, however small.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from bench.diagnosis.stuck import forward_tangent, revs_of
from cases.figures import run_case_of
from coupling.runfile import read_run
from coupling.tangent import DEFAULT_DELTA
from yade_rev import RevState


def forward_tangent_size(rev, state: RevState, n_steps: int) -> float:
    """The largest |entry| of the forward tangent dP/dF at ``state``: 4 runs of DEFAULT_DELTA from it against
    one at dF = 0, all of ``n_steps`` (so that the state's own drift over them cancels)."""
    at_rest = rev.advance(state, np.zeros((2, 2)), keep_state=False, n_steps=n_steps)[0].P
    return float(np.abs(forward_tangent(rev, state, at_rest, DEFAULT_DELTA, n_steps)).max())


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--steps", default="1,10,100,300", help="comma-separated numbers of DEM steps")
    parser.add_argument("--only", default="", help="comma-separated Gauss points (default: all)")
    parser.add_argument(
        "--tangent",
        action="store_true",
        help="also the forward tangent's largest entry (|A|, sigma0 units) before and after the longest run",
    )
    parser.add_argument(
        "--trust-states", action="store_true", help="read states signed by another user (a run made elsewhere)"
    )
    args = parser.parse_args(argv)
    only = {int(g) for g in args.only.split(",")} if args.only else None
    steps = [int(n) for n in args.steps.split(",")]
    case = run_case_of(args.folder)
    checkpoint = read_run(args.folder / "run.h5").checkpoint
    if checkpoint is None:
        raise SystemExit(f"{args.folder}: run.h5 has no checkpoint")
    revs = revs_of(case, len(checkpoint.keys))
    sigma0, min_steps = case.rev_spec.sigma0, case.rev_spec.quasi_static.min_steps
    print(f"{args.folder}: checkpoint at step {checkpoint.step}, min_steps {min_steps}")
    header = f"{'gp':>3s} {'|P|/sigma0':>10s} {'unbalanced':>10s} " + " ".join(f"{f'drift {n}':>10s}" for n in steps)
    print(header + (f" {'|A| before':>10s} {'|A| after':>10s} {'|P| after':>10s}" if args.tangent else ""))
    worst = []
    for g, key in sorted(checkpoint.keys.items()):
        if only is not None and g not in only:
            continue
        state = RevState.from_bytes(checkpoint.states[key], trust=args.trust_states)
        rev = revs(state.spec_key)
        scale = np.abs(state.P).max()
        drifts = []
        for n in steps:
            keep = args.tangent and n == steps[-1]  # the tangent after the last run only
            result, end = rev.advance(state, np.zeros((2, 2)), keep_state=keep, n_steps=n)
            drifts.append(np.abs(result.P - state.P).max() / scale)
        unbalanced = rev.unbalanced()
        worst.append((drifts[-1], g))
        row = f"{g:3d} {scale / sigma0:10.3f} {unbalanced:10.2e} " + " ".join(f"{d:10.2e}" for d in drifts)
        if args.tangent:
            before, after = (forward_tangent_size(rev, s, min_steps) / sigma0 for s in (state, end))
            row += f" {before:10.3g} {after:10.3g} {np.abs(end.P).max() / sigma0:10.3f}"
        print(row, flush=True)
    print("largest drift over", steps[-1], "steps:", ", ".join(f"GP {g} ({d:.1e})" for d, g in sorted(worst)[::-1][:4]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
