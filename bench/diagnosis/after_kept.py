"""Does a step kept at its best iterate make the next step expensive? REV runs around kept steps.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/after_kept.py RUN_FOLDER [RUN_FOLDER ...]

A step accepted at its best iterate (run.h5 ``noise_floor``) hands its imbalance, and a held tangent updated
by its stalled iterates, to the next step. If that were what makes steps expensive, the step after a kept
one would cost more than the step before it, which sits in the same hard stretch of the loading but
inherits nothing. For each run this prints the REV runs (mean, median) and iterations of: every step, the
kept steps, the step before a kept one (itself not after one), the step after a kept one; the REV runs per
point and Newton iterate of each group (the iterates of every attempt, cut ones and a kept attempt's stall
too, counted from run.log's lines: about 1 when no line search backtracks, 1 + its trials otherwise); and
the kept residual against the runs of the step that follows. Reads run.h5 and run.log (a finished or
partial run). Results: bench/diagnosis/README.md, section 16.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from coupling.runfile import read_run

#: fem's log lines: a failed attempt (its stall names the best iterate and the iterates after it), a step done.
FAILED = re.compile(r"fem\.solver: step \d+ to lam=\S+ failed \((?:.*\(iterate (\d+)\) for (\d+) iterates)?")
DONE = re.compile(r"fem\.solver: step (\d+) lam=\S+: (\d+) iterations")
#: a step kept at its best iterate: its attempt ran on for the stall's iterates after the best one's
KEPT = re.compile(
    r"fem\.newton: step to lam=\S+: accepted iterate \d+ at the noise floor.*\(iterate (\d+)\) for (\d+) iterates"
)


def iterates_per_step(log: Path, n_steps: int) -> np.ndarray:
    """(n_steps,) Newton iterates of every attempt of each step, the evaluation at each attempt's start
    included (NaN where a failed attempt does not say how many it made, e.g. a REV that failed)."""
    iterates, attempt, last = np.full(n_steps, np.nan), [], None
    for line in log.read_text().splitlines():
        if failed := FAILED.search(line):
            best, after = failed.groups()
            attempt.append(np.nan if best is None else int(best) + int(after) + 1)
        elif kept := KEPT.search(line):
            last = int(kept.group(1)) + int(kept.group(2)) + 1
        elif done := DONE.search(line):
            step = int(done.group(1))
            if step <= n_steps:  # a resumed run logs the steps after its checkpoint again: the last wins
                iterates[step - 1] = sum(attempt) + (int(done.group(2)) + 1 if last is None else last)
            attempt, last = [], None
    return iterates


def _row(name: str, mask: np.ndarray, runs: np.ndarray, columns: dict[str, np.ndarray], n_gp: int) -> str:
    if not mask.any():
        return f"  {name:<28} n = 0"
    per_iterate = runs[mask] / n_gp / columns["iterates"][mask]
    return (
        f"  {name:<28} n = {mask.sum():4d}  REV runs mean {runs[mask].mean():6.0f} median {np.median(runs[mask]):6.0f}"
        f"  iterations {columns['iterations'][mask].mean():5.2f}  cuts {int(columns['cuts'][mask].sum()):3d}"
        f"  runs per point and iterate {np.nanmedian(per_iterate):.2f}"
        f"  share of the runs {runs[mask].sum() / runs.sum():.2f}"
    )


def report(folder: Path) -> list[str]:
    """The lines printed for one run folder."""
    data = read_run(folder / "run.h5", checkpoint=False)
    runs, residual = data.column("rev_runs")[1:], data.column("residual")[1:]
    columns = {name: data.column(name)[1:] for name in ("iterations", "cuts")}
    columns["iterates"] = iterates_per_step(folder / "run.log", len(runs))
    n_gp = data.field("F").shape[1]
    kept = data.column("noise_floor")[1:].astype(bool)
    after = np.r_[False, kept[:-1]]
    before = np.r_[kept[1:], False] & ~after
    lines = [f"{folder}: {len(runs)} steps, {int(runs.sum())} REV runs, {int(kept.sum())} kept at their best iterate"]
    for name, mask in (
        ("every step", np.ones_like(kept)),
        ("kept steps", kept),
        ("the step before a kept one", before),
        ("the step after a kept one", after),
    ):
        lines.append(_row(name, mask, runs, columns, n_gp))
    followed = np.flatnonzero(kept[:-1])
    pairs = sorted(zip(residual[followed], runs[followed + 1], strict=True))
    lines.append("  kept residual: REV runs of the next step  " + "  ".join(f"{r:.3f}: {n:d}" for r, n in pairs))
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", type=Path, nargs="+", help="run folders (or OUT.partial of an unfinished run)")
    args = parser.parse_args(argv)
    for folder in args.folders:
        print("\n".join(report(folder)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
