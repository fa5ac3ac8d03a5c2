"""What the Gauss points of a stopped run look like at its last checkpoint: smooth or jumping, loading or softening.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/stuck.py RUN_FOLDER [--span 2e-4] [--points 9]
        [--relax case|none|relaxed] [--only 0,5,...] [--trust-states]

For every Gauss point g of the run's checkpoint (its committed REV states, read from run.h5), takes the
direction of its last committed increment d_g = dF_g / max|dF_g| (from the last two field records) and
reruns the REV from the committed state along t d_g for ``--points`` values of t in [-span, span]:

- non-smooth: the largest deviation of P(t) from its least-squares quadratic, relative to |P(span) - P(-span)|
  (a jump of the REV, a slip event, shows here; smooth responses give the relaxation noise only);
- slope ratio: the directional stiffness d . dP/dt for t > 0 (loading on) over t < 0 (unloading), from the
  quadratic (an elastic-plastic transition at the current state gives a ratio far below 1);
- the forward tangent at zero increment (4 more runs) and the smallest eigenvalue of its symmetric part
  (4 x 4, components (0,0), (0,1), (1,0), (1,1)), relative to the largest: negative means the point
  softens in some direction, which makes the assembled operator indefinite.

Prints one row per Gauss point (its coordinates) and the sorted worst ones. ``--relax`` reruns with the
run's own quasi-static settings (``case``), without relaxation (``none``, the shipped cases since session 6)
or with yade_rev's default relaxation (``relaxed``): the same committed states, another protocol.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from cases.figures import run_case_of
from cases.runner import material_options
from coupling.runfile import read_run
from coupling.tangent import DEFAULT_DELTA, UNIT_DIRECTIONS
from yade_rev import RevState, make_rev


def sweep(rev, state: RevState, direction: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """P (len(ts), 2, 2) after t d from ``state`` for every t (each run from the restored state)."""
    return np.array([rev.advance(state, t * direction, keep_state=False)[0].P for t in ts])


def analyse(ts: np.ndarray, P: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """(non-smooth, slope ratio) of the sweep P(t) (see the module's docstring)."""
    flat = P.reshape(len(ts), 4)
    basis = np.stack([np.ones_like(ts), ts, ts**2], axis=1)
    coefficients, *_ = np.linalg.lstsq(basis, flat, rcond=None)
    deviation = np.abs(basis @ coefficients - flat).max()
    change = np.abs(flat[-1] - flat[0]).max()
    d = direction.reshape(4)
    half = len(ts) // 2
    loading = np.polyfit(ts[half:], flat[half:] @ d, 1)[0]
    unloading = np.polyfit(ts[: half + 1], flat[: half + 1] @ d, 1)[0]
    return float(deviation / change), float(loading / unloading)


def forward_tangent(rev, state: RevState, P0: np.ndarray, delta: float, n_steps: int | None = None) -> np.ndarray:
    """The forward tangent dP/dF at ``state`` (4 x 4, components (0,0), (0,1), (1,0), (1,1)): 4 runs of ``delta``
    from it against ``P0``, of ``n_steps`` each (default: as many as the increment asks)."""
    columns = [
        (rev.advance(state, delta * e, keep_state=False, n_steps=n_steps)[0].P - P0).reshape(4) / delta
        for e in UNIT_DIRECTIONS
    ]
    return np.stack(columns, axis=1)


def tangent_eigen(rev, state: RevState, P0: np.ndarray, delta: float) -> float:
    """The smallest eigenvalue of the symmetric part of the forward tangent (4 x 4) over its largest |.|."""
    A = forward_tangent(rev, state, P0, delta)
    eigen = np.linalg.eigvalsh(0.5 * (A + A.T))
    return float(eigen[0] / np.abs(eigen).max())


def revs_of(case, n_gauss_points: int):
    """spec key -> the Rev of that sample (one per seed with pool.heterogeneous_seeds), made when first asked."""
    seeds = material_options(case, n_gauss_points).get("seeds") or [case.rev_spec.seed]
    specs = {spec.key(): spec for spec in (dataclasses.replace(case.rev_spec, seed=seed) for seed in set(seeds))}
    made: dict = {}

    def rev(key: str):
        if key not in made:
            made[key] = make_rev(specs[key])
        return made[key]

    return rev


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--span", type=float, default=2e-4)
    parser.add_argument("--points", type=int, default=9)
    parser.add_argument("--relax", choices=("case", "none", "relaxed"), default="case")
    parser.add_argument("--only", default="", help="comma-separated Gauss points (default: all)")
    parser.add_argument(
        "--trust-states", action="store_true", help="read states signed by another user (a run made elsewhere)"
    )
    args = parser.parse_args(argv)
    case = run_case_of(args.folder)
    if args.relax != "case":
        qs = case.rev_spec.quasi_static
        protocol = qs.loading_only() if args.relax == "none" else qs.relaxed()
        case = dataclasses.replace(case, rev_spec=dataclasses.replace(case.rev_spec, quasi_static=protocol))
    only = {int(g) for g in args.only.split(",") if g}
    data = read_run(args.folder / "run.h5")
    if data.checkpoint is None:
        raise SystemExit(f"{args.folder}: run.h5 has no checkpoint")
    checkpoint = data.checkpoint
    F = np.asarray(data.fields["F"])
    last_increment = F[-1] - F[-2]
    if not np.allclose(F[-1], checkpoint.committed_F, rtol=0, atol=1e-12):
        raise SystemExit(f"{args.folder}: the checkpoint is not the last field record")
    revs = revs_of(case, len(checkpoint.keys))
    ts = np.linspace(-args.span, args.span, args.points)
    rows = []
    print(f"{args.folder}: step {len(F) - 1}, {len(ts)} runs per point over +-{args.span:g}, relax: {args.relax}")
    print(f"{'gp':>3s} {'max|dF_last|':>12s} {'non-smooth':>10s} {'slope on/off':>12s} {'min eig/max':>11s}")
    for g, key in sorted(checkpoint.keys.items()):
        if only and g not in only:
            continue
        state = RevState.from_bytes(checkpoint.states[key], trust=args.trust_states)
        rev = revs(state.spec_key)
        scale = np.abs(last_increment[g]).max()
        direction = last_increment[g] / scale
        P = sweep(rev, state, direction, ts)
        non_smooth, slopes = analyse(ts, P, direction)
        eigen = tangent_eigen(rev, state, P[len(ts) // 2], DEFAULT_DELTA)
        rows.append((g, scale, non_smooth, slopes, eigen))
        print(f"{g:3d} {scale:12.3e} {non_smooth:10.2e} {slopes:12.3f} {eigen:11.3f}", flush=True)
    worst = sorted(rows, key=lambda r: -r[2])[:4]
    print("most non-smooth:", ", ".join(f"GP {g} ({n:.1e})" for g, _, n, _, _ in worst))
    softening = [r for r in rows if r[4] < 0]
    print(
        "softening (negative eigenvalue of sym A):", ", ".join(f"GP {r[0]} ({r[4]:.2f})" for r in softening) or "none"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
