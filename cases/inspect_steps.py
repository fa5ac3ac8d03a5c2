"""The views of ``cases inspect`` read from run.h5 alone: ``steps``, ``work`` and ``lost``.

- steps: one line per committed step (load factor, Newton iterations, cuts, REV runs, DEM steps, residual,
  wall time, and whether it was kept at its best iterate, converged at the measured floor or stabilised),
  then what the steps kept at their best iterate cost next to the steps around them.
- work: every step's work f_int . du recomputed from the saved fields, against run.h5's own, and what the
  stabilised steps' springs took out of it (cases.results.stabilised_steps).
- lost: which Gauss points' REVs lost their stress (largest |P| entry below a fraction of sigma0), when,
  and at what F, det F and void ratio; with ``--modes`` how many zero-energy modes the mesh has when those
  points carry no stiffness.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cases.build import make_mesh
from cases.inspect_folder import View, case_of, positive, read
from cases.results import stabilised_steps
from fem.assembly import Assembler
from fem.materials import SaintVenantKirchhoff


def _flags(run, k: int) -> str:
    """The notes of record k: kept at its best iterate, converged at the measured floor, stabilised."""
    notes = []
    for column, note in (("noise_floor", "kept"), ("floor_converged", "at floor")):
        values = run.column(column)
        if values is not None and bool(values[k]):
            notes.append(note)
    force = run.column("stabilising")
    if force is not None and np.nan_to_num(force[k]) > 0:
        notes.append(f"stabilised {force[k]:.1e}")
    return ", ".join(notes)


def _group(name: str, mask: np.ndarray, runs: np.ndarray, iterations: np.ndarray) -> str:
    if not mask.any():
        return f"  {name:<27} none"
    return (
        f"  {name:<27} {int(mask.sum()):4d} step(s): REV runs mean {runs[mask].mean():7.1f}, median "
        f"{np.median(runs[mask]):6.0f}; Newton iterations mean {iterations[mask].mean():5.2f}"
    )


def show_steps(folder: Path, options: argparse.Namespace) -> list[str]:
    """One line per committed step of run.h5: load factor, Newton iterations, cuts, REV runs, DEM steps,
    residual, wall time, and whether the step was kept at its best iterate, converged at the measured floor
    or stabilised; then the REV runs of the steps kept at their best iterate against the steps just before
    them (same stretch of the loading, nothing inherited) and just after them."""
    run = read(folder)
    n = run.n_records - 1

    def filled(name: str) -> np.ndarray:  # 0 in every row of a column the file lacks
        values = run.column(name)
        return np.zeros(n + 1) if values is None else np.nan_to_num(np.asarray(values, dtype=float))

    column = {name: filled(name) for name in ("load_factor", "iterations", "cuts", "rev_runs", "dem_steps")}
    residual, wall = run.column("residual"), run.column("wall_time")
    lines = [
        f"{folder}: {n} committed step(s), status {run.status}" + (f": {run.message}" if run.message else ""),
        f"{'step':>5} {'load':>8} {'iter':>4} {'cuts':>4} {'REV runs':>8} {'DEM steps':>10} {'residual':>9} "
        f"{'wall s':>7}  notes",
    ]
    for k in range(1, n + 1):
        lines.append(
            f"{k:5d} {column['load_factor'][k]:8.4f} {int(column['iterations'][k]):4d} {int(column['cuts'][k]):4d} "
            f"{int(column['rev_runs'][k]):8d} {int(column['dem_steps'][k]):10d} {residual[k]:9.2e} {wall[k]:7.1f}  "
            f"{_flags(run, k)}".rstrip()
        )
    if n == 0:
        return lines
    runs, iterations = column["rev_runs"][1:], column["iterations"][1:]
    lines.append(
        f"in all: {int(iterations.sum())} Newton iterations, {int(column['cuts'][1:].sum())} cut(s), "
        f"{int(runs.sum())} REV runs, {int(column['dem_steps'][1:].sum())} DEM steps, {wall[1:].sum():.1f} s"
    )
    kept_column = run.column("noise_floor")
    kept = np.zeros(n, dtype=bool) if kept_column is None else np.asarray(kept_column[1:], dtype=bool)
    if kept.any():
        # A kept step hands its imbalance to the next one; the step before it shares its stretch of the
        # loading but inherits nothing: comparing the two says whether keeping made the next step expensive.
        after = np.r_[False, kept[:-1]]
        before = np.r_[kept[1:], False] & ~after
        lines.append("steps kept at their best iterate, and the steps around them:")
        for name, mask in (
            ("every step", np.ones(n, dtype=bool)),
            ("kept steps", kept),
            ("the step before a kept one", before),
            ("the step after a kept one", after),
        ):
            lines.append(_group(name, mask, runs, iterations))
    return lines


def step_work(folder: Path, run) -> np.ndarray:
    """(n_records,) the work f_int . du of each record's step from the fields (0 for record 0)."""

    assembler = Assembler(make_mesh(case_of(folder)))
    u, P = run.field("u"), run.field("P")
    work = np.zeros(len(u))
    for k in range(1, len(u)):
        work[k] = float(np.dot(assembler.internal_force(P[k]), (u[k] - u[k - 1]).reshape(-1)))
    return work


def show_work(folder: Path, options: argparse.Namespace) -> list[str]:
    """Every step's work f_int . du recomputed from the saved fields (f_int assembled from each record's P,
    du its displacement increment), checked against run.h5's own, the stabilised steps with those after
    them, and the springs' work (the energy the stabilisation held back) as a share of the run's work."""

    run = read(folder)
    work = step_work(folder, run)
    lines = [f"{folder}: {len(work) - 1} step(s), the run's work {np.abs(work[1:]).sum():.4g} (sum of |f_int . du|)"]
    recorded = run.column("work")
    if recorded is not None:
        known = np.isfinite(recorded) & (np.arange(len(work)) > 0)
        if known.any():
            scale = max(np.abs(recorded[known]).max(), 1e-300)
            gap = np.abs(work[known] - recorded[known]).max() / scale
            lines.append(
                f"work recomputed from the fields against run.h5's own ({int(known.sum())} steps): gap {gap:.1e}"
            )
    force = np.nan_to_num(run.column("stabilising")) if run.column("stabilising") is not None else np.zeros(len(work))
    springs = run.column("stabilising_work")
    springs = np.zeros(len(work)) if springs is None else np.nan_to_num(springs)
    shown = set()
    for k in np.flatnonzero(force > 0):
        shown.update(range(max(k - 1, 1), min(k + options.around + 1, len(work))))
    if shown:
        lam = run.column("load_factor")
        lines.append(f"{'step':>5} {'load':>8} {'stabilising':>11} {'springs work':>12} {'step work':>10}")
        for k in sorted(shown):
            lines.append(f"{k:5d} {lam[k]:8.4f} {force[k]:11.3g} {springs[k]:12.3g} {work[k]:10.3g}")
    numbers = stabilised_steps(run, work)
    lines.append(
        f"{numbers.get('stabilised', 0)} stabilised step(s); the springs' work {springs[1:].sum():.4g}: "
        f"{100 * numbers.get('stabilising_work_share', 0.0):.2f} % of the run's"
    )
    return lines


def zero_modes(case, dead: list[int]) -> tuple[int, int]:
    """Zero eigenvalues (below 1e-10 of the largest with every point alive) of the case's stiffness with the
    Gauss points ``dead`` without stiffness and an isotropic one (lambda = mu = 1) elsewhere, the fixed and
    platen components held; and the number of free DOFs."""

    mesh = make_mesh(case)
    assembler = Assembler(mesh)
    identity = np.repeat(np.eye(2)[None], assembler.weights.size, axis=0)
    _, alive = SaintVenantKirchhoff(lam=1.0, mu=1.0).evaluate(identity)  # the isotropic stiffness at F = I
    A = alive.copy()
    A[list(dead)] = 0.0
    held = set()
    for boundary in case.boundary:
        for node in mesh.node_set(boundary.set):
            held |= {2 * int(node) + "xy".index(c) for c in (boundary.fix or "") + (boundary.platen or "")}
    free = np.array(sorted(set(range(assembler.n_dofs)) - held))

    def eigenvalues(tangent: np.ndarray) -> np.ndarray:
        return np.linalg.eigvalsh(assembler.stiffness(tangent).toarray()[np.ix_(free, free)])

    return int(np.sum(eigenvalues(A) < 1e-10 * eigenvalues(alive).max())), len(free)


def show_lost(folder: Path, options: argparse.Namespace) -> list[str]:
    """The Gauss points whose REV lost its stress (largest |P| entry below --below x sigma0: its discs no
    longer carry load, a point the FEM cannot push back): the first such record, its F, det F and void
    ratio then and at the last record, and how many points were below from which step. With --modes GP ...:
    how many zero-energy modes the case's mesh has when those points carry no stiffness."""
    case = case_of(folder)
    positive(options.below, "--below")
    if options.modes is not None:
        n_zero, n_free = zero_modes(case, options.modes)
        dead = ", ".join(str(g) for g in options.modes) or "none"
        return [f"{folder}: Gauss points without stiffness {dead}: {n_zero} zero-energy mode(s) of {n_free} free DOFs"]
    run = read(folder)
    size = np.abs(run.P).max(axis=(2, 3)) / case.rev_spec.sigma0  # (n_records, n_gp)
    load, F, void_ratio = run.column("load_factor"), run.F, run.void_ratio
    lost = size < options.below
    lines = [f"{folder}: {run.n_records - 1} step(s), status {run.status}; points with |P| < {options.below:g} sigma0:"]
    for gp in np.flatnonzero(lost.any(axis=0)):
        first = int(np.argmax(lost[:, gp]))
        lines.append(
            f"  GP {gp:3d} from step {first} (load {load[first]:.4f}): F {np.round(F[first, gp], 4).tolist()}, "
            f"det F {np.linalg.det(F[first, gp]):.4f}, e {void_ratio[first, gp]:.3f}; last: det F "
            f"{np.linalg.det(F[-1, gp]):.4f}, e {void_ratio[-1, gp]:.3f}, |P| {size[-1, gp]:.3f} sigma0"
        )
    counts = lost.sum(axis=1)
    changes = [0] + [k for k in range(1, len(counts)) if counts[k] != counts[k - 1]]
    lines.append("points below, from step: " + ", ".join(f"{counts[k]} from {k}" for k in changes))
    return lines


def _steps_options(parser: argparse.ArgumentParser) -> None:
    return None


def _work_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--around", type=int, default=5, help="steps shown after each stabilised one (default 5)")


def _lost_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--below", type=float, default=0.05, help="the fraction of sigma0 (default 0.05)")
    parser.add_argument(
        "--modes", type=int, nargs="*", metavar="GP", help="count the mesh's zero-energy modes with these points dead"
    )


VIEWS = (
    View("steps", "one line per committed step: load, iterations, cuts, REV runs, residual, kept/stabilised",
         _steps_options, show_steps),
    View("work", "the stabilised steps' work against the run's own work, step by step", _work_options, show_work),
    View("lost", "which Gauss points lost their stress, and when (from the fields)", _lost_options, show_lost),
)  # fmt: skip
