"""The REV's noise floor at the Gauss points of a stalled step, mapped to a residual floor.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/noise.py --out DIR [--step 1] [--eps 1e-8 1e-7 1e-6]
        [--attempts attempts.pkl] [--only 0 1 ...] [--preset none --set KEY=VALUE ...]

From DIR/step-K.pkl (committed REV states after step K) and DIR/attempts.pkl (written by
``stall.py trace``), takes the first failed or floor-accepted attempt after step K and its best
iterate; for every Gauss point g reruns the iterate's increment dF_g and dF_g + eps E_g (E_g a random
direction with largest entry 1, two draws) with ``Rev.advance`` from the committed state. The
non-smooth part of the stress change, dP_g - A_g : eps E_g (A_g the iterate's tangent), is what
no Newton correction of size eps can control; assembled like the residual
(fem.assembly.Assembler.internal_force, free DOFs, divided by the residual's scale) it is the
residual floor. Repeated for relaxation variants (stress averaged over the end of the relaxation,
a longer averaged relaxation, tighter relax_tolerance), with their DEM steps per run.
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bench.diagnosis.instrument import free_residual, per_gauss_point_forces
from bench.diagnosis.stall import _Inert, load, read_attempts
from cases import build
from fem.discretisation import Discretisation
from yade_rev import QuasiStatic, Rev, RevState, omega, scene
from yade_rev.relaxation import RELAX_CHECK_EVERY
from yade_rev.rev import first_piola


@dataclass(frozen=True)
class Relaxation:
    """How the stress of one run is read: QuasiStatic knobs, plus averaging of the Cauchy stress over
    the last ``window`` relaxation steps (sampled every ``every``) and ``extra`` steps after it."""

    name: str
    quasi_static: QuasiStatic
    window: int = 0
    extra: int = 0
    every: int = 5


def relaxations(base: QuasiStatic) -> list[Relaxation]:
    return [
        Relaxation("default", base),
        Relaxation("average last 50 of the relaxation", base, window=50),
        Relaxation("default + 200 steps, averaged", base, window=0, extra=200),
        Relaxation("relax_tolerance 1e-4", replace(base, relax_tolerance=1e-4)),
        Relaxation("relax_tolerance 1e-5, min 300", replace(base, relax_tolerance=1e-5, min_relax_steps=300)),
    ]


def run(rev: Rev, state: RevState, dF: np.ndarray, how: Relaxation) -> tuple[np.ndarray, int]:
    """P (2, 2) after dF from ``state`` read as ``how`` says, and the DEM steps it took."""
    rev.restore(state)
    result = rev.deform(dF, quasi_static=how.quasi_static, relax=False)
    qs = how.quasi_static
    O = omega()
    samples: list[np.ndarray] = []
    steps = 0

    def advance(n: int, sample: bool) -> None:
        nonlocal steps
        for i in range(n):
            O.step()
            steps += 1
            if sample and i % how.every == 0:
                samples.append(scene.cauchy_stress())

    # The relaxation of Rev.deform, keeping the stresses of its last `window` steps.
    advance(qs.min_relax_steps, False)
    while scene.unbalanced() > qs.relax_tolerance and steps < qs.max_relax_steps:
        advance(RELAX_CHECK_EVERY, False)
    if how.window:
        advance(how.window, True)  # an equivalent relaxation: the window continues it
    if how.extra:
        advance(how.extra, True)
    F = scene.deformation_gradient()
    sigma = np.mean(samples, axis=0) if samples else scene.cauchy_stress()
    return first_piola(F, sigma), result.dem_steps + steps


def stalled_iterate(attempts: list, lam_after: float):
    """The first attempt after lam_after that did not converge (failed, floor, stopped) and its best iterate."""
    for attempt in attempts:
        if attempt.lam > lam_after + 1e-12 and not attempt.outcome.startswith("converged"):
            k = int(np.argmin([it.residual for it in attempt.iterates[1:]])) + 1
            return attempt, attempt.iterates[k], k
    raise SystemExit(f"no stalled attempt after lam={lam_after}")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True)
    parser.add_argument("--step", type=int, default=1)
    parser.add_argument("--eps", type=float, nargs="+", default=[1e-8, 1e-7, 1e-6])
    parser.add_argument("--draws", type=int, default=2)
    parser.add_argument("--attempts", default="attempts.pkl", help="file in --out with the recorded attempts")
    parser.add_argument("--only", type=int, nargs="*", help="indices of the relaxation variants to run")
    parser.add_argument("--preset", default="quick", help='case preset; "none" for the paper size (400 discs)')
    parser.add_argument("--set", action="append", default=[], help="case override KEY=VALUE (as the CLI)")
    args = parser.parse_args(argv)
    case = load(args.set, None if args.preset == "none" else args.preset)
    mesh = build.make_mesh(case)
    out = Path(args.out)
    checkpoint = pickle.loads((out / f"step-{args.step}.pkl").read_bytes())
    _, attempts = read_attempts(out / args.attempts)
    attempt, it, k = stalled_iterate(attempts, checkpoint["load_factor"])
    spec = case.rev_spec
    rev = Rev(spec)
    n_gp = mesh.n_gauss_points
    states = [RevState.from_bytes(checkpoint["states"][checkpoint["keys"][g]]) for g in range(n_gp)]
    dF = it.F - checkpoint["committed_F"]
    disc = Discretisation(build.problem(case, _Inert(), mesh))
    _, scale = free_residual(disc, it.u, it.P, attempt.lam)
    print(f"attempt to lam={attempt.lam:.4g} ({attempt.outcome}); iterate {k}, residual {it.residual:.3e}; "
          f"max |dF| {np.abs(dF).max():.2e}; residual scale {scale:.4e}")  # fmt: skip
    rng = np.random.default_rng(0)
    directions = rng.standard_normal((args.draws, n_gp, 2, 2))
    directions /= np.abs(directions).reshape(args.draws, n_gp, -1).max(axis=2)[:, :, None, None]
    variants = relaxations(spec.quasi_static)
    for index in args.only if args.only is not None else range(len(variants)):
        measure(variants[index], rev, states, dF, directions, args.eps, it, disc, scale)
    return 0


def measure(how, rev, states, dF, directions, eps_list, it, disc, scale) -> None:
    """Print, for one relaxation variant, the non-smooth stress change per eps and its residual floor."""
    n_gp = len(states)
    started = time.perf_counter()
    base = [run(rev, states[g], dF[g], how) for g in range(n_gp)]
    P0 = np.array([b[0] for b in base])
    steps = [b[1] for b in base]
    sigma0 = 1e5
    gap = np.abs(P0 - it.P).max() / sigma0
    print(f"-- {how.name}: DEM steps per run {int(np.median(steps))} (min {min(steps)}, max {max(steps)}); "
          f"max |P - P_newton| {gap:.2e} sigma0")  # fmt: skip
    free = disc.bc.free
    for eps in eps_list:
        floors, per_gp_sp, raw_sp = [], [], []
        for E in directions:
            P1 = np.array([run(rev, states[g], dF[g] + eps * E[g], how)[0] for g in range(n_gp)])
            rough = P1 - P0 - (np.einsum("giJkL,gkL->giJ", it.A, eps * E) if it.A is not None else 0.0)
            raw_sp.append(np.abs(P1 - P0).reshape(n_gp, -1).max(axis=1) / sigma0)
            per_gp_sp.append(np.abs(rough).reshape(n_gp, -1).max(axis=1) / sigma0)
            per_gp = per_gauss_point_forces(disc.assembler, rough)[:, free]
            floors.append(np.linalg.norm(per_gp.sum(axis=0)) / scale)
        sp = np.max(per_gp_sp, axis=0)
        worst = np.argsort(sp)[::-1][:3]
        print(f"   eps {eps:.0e}: |dP| median {np.median(raw_sp):.1e}, non-smooth |dP - A:dF| median "
              f"{np.median(sp):.1e} max {sp.max():.1e} sigma0 (GPs {worst.tolist()}); residual floor "
              f"{', '.join(f'{f:.1e}' for f in floors)}", flush=True)  # fmt: skip
    print(f"   ({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
