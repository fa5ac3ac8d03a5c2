"""The ``selective`` view of ``cases inspect``: where the REVs ran, and which points the indicator would rest.

Per committed step, from run.h5's fields: the increment |dF| of the Gauss points (largest entry; median and
largest over the points), how many points unload (their stress ratio q/p below the largest they reached,
the indicator coupling.selective rests a linear point on), and, for a run made with ``[selective] enabled``,
its active and verified points and the verified points' largest relative stress error.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cases.inspect_folder import View, read
from coupling.selective import stress_ratio


def _options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--points", action="store_true", help="also each step's active (1) / resting (0) points")


def show_selective(folder: Path, options: argparse.Namespace) -> list[str]:
    """Per committed step: load factor, the points' increment |dF| (median, largest), the points unloading
    (q/p below the largest they reached), REV runs, DEM steps and, when the run was selective, its active and
    verified points and the verified points' largest relative error; ``--points``: the field ``active``."""
    run = read(folder)
    F, P = run.F, run.P
    n_gp = F.shape[1]
    dF = np.abs(np.diff(F, axis=0)).reshape(len(F) - 1, n_gp, -1).max(axis=2)  # (n_steps, n_gp)
    ratios = np.stack([stress_ratio(p) for p in P])  # (n_records, n_gp)
    largest = np.maximum.accumulate(ratios, axis=0)
    unloading = ratios[1:] < largest[:-1]
    selective = run.column("active_points") is not None
    lines = [
        f"{folder}: {len(dF)} committed step(s), {n_gp} Gauss points"
        + ("" if selective else " (not selective: what the indicator sees)"),
        "step  load     |dF| median  largest  unloading  REV runs  DEM steps"
        + ("  active verified error" if selective else ""),
    ]
    columns = {name: run.column(name) for name in ("load_factor", "rev_runs", "dem_steps")}
    for k in range(len(dF)):
        line = (
            f"{k + 1:4d}  {columns['load_factor'][k + 1]:.4f}  {np.median(dF[k]):.2e}  {dF[k].max():.2e}"
            f"  {int(unloading[k].sum()):5d}/{n_gp:<4d} {int(columns['rev_runs'][k + 1]):8d}"
            f"  {int(columns['dem_steps'][k + 1]):9d}"
        )
        if selective:
            line += (
                f"  {int(run.column('active_points')[k + 1]):6d} {int(run.column('verified_points')[k + 1]):8d}"
                f"  {run.column('verify_error')[k + 1]:.2e}"
            )
        lines.append(line)
    if options.points and run.field("active") is not None:
        lines.append("active (1: the REV ran) per step, points in order:")
        lines += [f"{k:4d}  " + "".join(str(int(a)) for a in row) for k, row in enumerate(run.field("active"))]
    return lines


VIEWS = (View("selective", "where the REVs ran; the points' |dF| and unloading per step", _options, show_selective),)
