"""How rough a Gauss point's response is at Newton's scale, with and without the relaxation after an increment.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/relaxation_jumps.py RUN_FOLDER [--gp 0] [--size 1e-3]
        [--span 2e-5] [--points 21]

From the committed state of Gauss point ``--gp`` at the run's checkpoint (read from run.h5), reruns the REV
for the increments t d, t in size +- span (``--points`` values, each run from the restored state), d the
point's last committed increment scaled to max |d| = 1: once loading only (no relaxation) and once with
yade_rev's default relaxation (at least 100 steps, then 10-step blocks until the unbalanced force is below
1e-3). Prints, for each protocol, the largest deviation of P(t) . d from its least-squares quadratic and the
largest change between neighbouring t, both relative to |P . d|, and the relaxation lengths met.
Neighbouring increments that relax for different numbers of blocks give different stresses: a jump on the
scale of Newton's last corrections (bench/diagnosis/README.md, section 9).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from cases.figures import run_case_of
from coupling.runfile import read_run
from yade_rev import RevState, make_rev


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--gp", type=int, default=0)
    parser.add_argument("--size", type=float, default=1e-3, help="the increment's size, max |dF| (default 1e-3)")
    parser.add_argument("--span", type=float, default=2e-5)
    parser.add_argument("--points", type=int, default=21)
    args = parser.parse_args(argv)
    case = run_case_of(args.folder)
    data = read_run(args.folder / "run.h5")
    if data.checkpoint is None:
        raise SystemExit(f"{args.folder}: run.h5 has no checkpoint")
    F = np.asarray(data.fields["F"])
    last = (F[-1] - F[-2])[args.gp]
    direction = (last / np.abs(last).max()).reshape(4)
    state = RevState.from_bytes(data.checkpoint.states[data.checkpoint.keys[args.gp]])
    ts = args.size + np.linspace(-args.span, args.span, args.points)
    print(f"{args.folder}: GP {args.gp}, increments {args.size:g} +- {args.span:g} along its last one")
    own = case.rev_spec.quasi_static
    for name, qs in (("loading only", own.loading_only()), ("relaxed", own.relaxed())):
        rev = make_rev(dataclasses.replace(case.rev_spec, quasi_static=qs))
        results = [rev.advance(state, t * direction.reshape(2, 2), keep_state=False)[0] for t in ts]
        along = np.array([r.P.reshape(4) @ direction for r in results])
        scale = np.abs(along).mean()
        off = np.abs(along - np.polyval(np.polyfit(ts, along, 2), ts)).max() / scale
        steps = np.abs(np.diff(along)) / scale
        relax = sorted({r.relax_steps for r in results})
        print(
            f"  {name:12s}: off its quadratic {off:.2e}, neighbours differ by up to {steps.max():.2e} "
            f"(median {np.median(steps):.2e}); relaxation lengths {relax[0]}..{relax[-1]} ({len(relax)} distinct)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
