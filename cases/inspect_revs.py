"""The views of ``cases inspect`` that rerun the committed REV states of a run's checkpoint: ``stuck`` and
``drift``. Each REV run starts from the state read from run.h5 (nothing of the run folder is changed).

- stuck: along each Gauss point's last committed increment, is its response smooth or jumping, loading
  or unloading, and does its forward tangent soften (a negative eigenvalue of its symmetric part makes the
  assembled operator indefinite)?
- drift: how far each committed state's stress moves when it is merely run on at fixed F (a state that
  still moves, as an unrelaxed one does, drifts over the few steps any increment runs: a point whose drift
  exceeds Newton's tolerance cannot be balanced to it by any correction).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from cases.errors import CaseError
from cases.inspect_folder import View, case_of, numbers, points, positive, with_checkpoint
from cases.runner import pool_options
from coupling.tangent import DEFAULT_DELTA, UNIT_DIRECTIONS
from yade_rev import RevState, make_rev


def revs_of(case, n_gauss_points: int):
    """spec key -> the Rev of that sample (one per seed with pool.heterogeneous_seeds), made when first asked."""

    seeds = pool_options(case, n_gauss_points).get("seeds") or [case.rev_spec.seed]
    specs = {spec.key(): spec for spec in (dataclasses.replace(case.rev_spec, seed=seed) for seed in set(seeds))}
    made: dict = {}

    def rev(key: str):
        if key not in made:
            made[key] = make_rev(specs[key])
        return made[key]

    return rev


def forward_tangent(rev, state, P0: np.ndarray, delta: float, n_steps: int | None = None) -> np.ndarray:
    """The forward tangent dP/dF at ``state`` (4 x 4, components (0,0), (0,1), (1,0), (1,1)): 4 runs of
    ``delta`` from it against P0 (2, 2), of ``n_steps`` each (default: as many as the increment asks)."""

    columns = [
        (rev.advance(state, delta * e, keep_state=False, n_steps=n_steps)[0].P - P0).reshape(4) / delta
        for e in UNIT_DIRECTIONS
    ]
    return np.stack(columns, axis=1)


def analyse(ts: np.ndarray, P: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """(non-smooth, slope ratio) of a sweep P(t) (len(ts), 2, 2) along ``direction`` (2, 2): the largest
    deviation of P from its least-squares quadratic over |P(t_max) - P(t_min)|, and the directional slope
    d . dP/dt for t > 0 over that for t < 0."""
    flat = P.reshape(len(ts), 4)
    basis = np.stack([np.ones_like(ts), ts, ts**2], axis=1)
    coefficients, *_ = np.linalg.lstsq(basis, flat, rcond=None)
    deviation = np.abs(basis @ coefficients - flat).max()
    change = max(np.abs(flat[-1] - flat[0]).max(), 1e-300)
    d = direction.reshape(4)
    half = len(ts) // 2
    loading = np.polyfit(ts[half:], flat[half:] @ d, 1)[0]
    unloading = np.polyfit(ts[: half + 1], flat[: half + 1] @ d, 1)[0]
    return float(deviation / change), float(loading / unloading) if unloading else float("nan")


def _states(folder: Path, options: argparse.Namespace, view: str):
    """The case (with the chosen relaxation), the run, and (Gauss point, its committed RevState) to rerun."""

    case = case_of(folder)
    relax = getattr(options, "relax", "case")
    if relax != "case":
        qs = case.rev_spec.quasi_static
        protocol = qs.loading_only() if relax == "none" else qs.relaxed()
        case = dataclasses.replace(case, rev_spec=dataclasses.replace(case.rev_spec, quasi_static=protocol))
    run = with_checkpoint(folder, view)
    checkpoint = run.checkpoint
    chosen = points(options.only, len(checkpoint.keys))
    states = [
        (g, RevState.from_bytes(checkpoint.states[checkpoint.keys[g]], trust=options.trust_states)) for g in chosen
    ]
    return case, run, states


def show_stuck(folder: Path, options: argparse.Namespace) -> list[str]:
    """Reruns every Gauss point's committed REV of the run's checkpoint along the direction of its last
    committed increment d = dF / max|dF| (the last two field records), for --points values of t in
    [-span, span]: non-smooth is the largest deviation of P(t) from its quadratic over the change of P (a
    slip event shows here); the slope ratio is the directional stiffness loading on (t > 0) over unloading
    (t < 0); min eig/max is the smallest eigenvalue of the symmetric part of the forward tangent (4 more
    runs) over its largest (negative: the point softens). --relax reruns with the case's quasi-static
    protocol, without relaxation (none) or with yade_rev's default one (relaxed)."""

    positive(options.span, "--span")
    if options.points < 3:
        raise CaseError(f"--points {options.points}: expected at least 3")
    case, run, states = _states(folder, options, "stuck")
    F = run.F
    if len(F) < 2 or not np.allclose(F[-1], run.checkpoint.committed_F, rtol=0, atol=1e-12):
        raise CaseError(f"{folder}: its checkpoint is not its last field record: no last increment to follow")
    last_increment = F[-1] - F[-2]
    revs = revs_of(case, len(run.checkpoint.keys))
    ts = np.linspace(-options.span, options.span, options.points)
    lines = [
        f"{folder}: checkpoint at step {run.checkpoint.step}, {len(ts)} runs per point over +-{options.span:g}, "
        f"relaxation: {options.relax}",
        f"{'gp':>3} {'max|dF_last|':>12} {'non-smooth':>10} {'slope on/off':>12} {'min eig/max':>11}",
    ]
    rows = []
    for g, state in states:
        rev = revs(state.spec_key)
        scale = float(np.abs(last_increment[g]).max())
        if scale == 0.0:
            lines.append(f"{g:3d} {scale:12.3e}  (no last increment: not loaded)")
            continue
        direction = last_increment[g] / scale
        P = np.array([rev.advance(state, t * direction, keep_state=False)[0].P for t in ts])
        non_smooth, slopes = analyse(ts, P, direction)
        A = forward_tangent(rev, state, P[len(ts) // 2], DEFAULT_DELTA)
        eigen = np.linalg.eigvalsh(0.5 * (A + A.T))
        rows.append((g, non_smooth, float(eigen[0] / np.abs(eigen).max())))
        lines.append(f"{g:3d} {scale:12.3e} {non_smooth:10.2e} {slopes:12.3f} {rows[-1][2]:11.3f}")
    worst = sorted(rows, key=lambda row: -row[1])[:4]
    lines.append("most non-smooth: " + (", ".join(f"GP {g} ({n:.1e})" for g, n, _ in worst) or "none"))
    softening = ", ".join(f"GP {g} ({e:.2f})" for g, _, e in rows if e < 0) or "none"
    lines.append(f"softening (negative eigenvalue of the tangent's symmetric part): {softening}")
    return lines


def show_drift(folder: Path, options: argparse.Namespace) -> list[str]:
    """Reruns every Gauss point's committed REV of the run's checkpoint at dF = 0 for each number of DEM
    steps of --steps, and prints |P(n) - P_committed| (largest entry) over |P_committed|, with the
    unbalanced force ratio after the last run. The material answers a zero increment with the committed P
    itself (no run), but any other increment, however small, runs at least min_steps steps over which an
    unrelaxed state goes on moving. --tangent: also the forward tangent's largest entry (in sigma0) before
    and after the longest run, each from runs of min_steps steps against one at dF = 0."""

    steps = numbers(options.steps, "--steps")
    case, run, states = _states(folder, options, "drift")
    revs = revs_of(case, len(run.checkpoint.keys))
    sigma0, min_steps = case.rev_spec.sigma0, case.rev_spec.quasi_static.min_steps
    zero = np.zeros((2, 2))

    def tangent_size(rev, state) -> float:
        at_rest = rev.advance(state, zero, keep_state=False, n_steps=min_steps)[0].P
        return float(np.abs(forward_tangent(rev, state, at_rest, DEFAULT_DELTA, min_steps)).max()) / sigma0

    header = f"{'gp':>3} {'|P|/sigma0':>10} {'unbalanced':>10} " + " ".join(f"{f'drift {n}':>10}" for n in steps)
    lines = [
        f"{folder}: checkpoint at step {run.checkpoint.step}, min_steps {min_steps}",
        header + (f" {'|A| before':>10} {'|A| after':>10}" if options.tangent else ""),
    ]
    worst = []
    for g, state in states:
        rev = revs(state.spec_key)
        scale = max(float(np.abs(state.P).max()), 1e-300)
        drifts, end = [], state
        for n in steps:
            result, end = rev.advance(state, zero, keep_state=options.tangent and n == steps[-1], n_steps=n)
            drifts.append(float(np.abs(result.P - state.P).max()) / scale)
        row = f"{g:3d} {scale / sigma0:10.3f} {rev.unbalanced():10.2e} " + " ".join(f"{d:10.2e}" for d in drifts)
        if options.tangent:
            row += f" {tangent_size(rev, state):10.3g} {tangent_size(rev, end):10.3g}"
        lines.append(row)
        worst.append((drifts[-1], g))
    largest = ", ".join(f"GP {g} ({d:.1e})" for d, g in sorted(worst, reverse=True)[:4])
    lines.append(f"largest drift over {steps[-1]} steps: {largest}")
    return lines


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--only", default="", metavar="GP,...", help="comma-separated Gauss points (default: all)")
    parser.add_argument(
        "--trust-states", action="store_true", help="read REV states signed by another user (a run made elsewhere)"
    )


def _stuck_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--span", type=float, default=2e-4, help="largest |t| of the sweep (default 2e-4)")
    parser.add_argument("--points", type=int, default=9, help="values of t (default 9)")
    parser.add_argument("--relax", choices=("case", "none", "relaxed"), default="case", help="the REVs' protocol")
    _common(parser)


def _drift_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", default="1,10,100", help="comma-separated numbers of DEM steps (default 1,10,100)")
    parser.add_argument("--tangent", action="store_true", help="also the forward tangent before and after")
    _common(parser)


VIEWS = (
    View("stuck", "rerun each Gauss point's committed REV along its last increment: smooth? softening?",
         _stuck_options, show_stuck),
    View("drift", "how far each committed state's stress moves when run on at fixed F", _drift_options, show_drift),
)  # fmt: skip
