"""Why the rough-platen drained case stalls in Newton: measured from outside fem (issue 17).

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/stall.py trace --out DIR [--minutes 25] [--set K=V ...]
    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/stall.py variants --out DIR --step 1 [--only NAME ...]
    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/stall.py report --out DIR

``trace`` runs ``biaxial-drained-rough --preset quick`` (in-process pool: one core) with fem.solver
instrumented (bench/diagnosis/instrument.py) and prints, per attempt and iterate: the relative
residual, the largest |dF| asked of a Gauss point, the line search's trial step lengths and g(s)/g0,
and the exact split of the next residual into the linear model, the Gauss points' linearisation
errors (largest three named) and the follower load's, and by DOF group. Every converged step's
committed state goes to DIR/step-K.pkl, every attempt's iterates to DIR/attempts.pkl.

``variants`` retries the step after checkpoint K, never committing, with one change at a time:
the follower load stiffness dropped, rest_tangent "strategy", tangent "modified", tangent "elastic",
fem's trust region off (the first diagnosis's prototype of it is fem's ``trust_radius`` since).
"""

from __future__ import annotations

import argparse
import logging
import pickle
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import coupling
from bench.diagnosis.instrument import Recorder, TimeLimit
from bench.diagnosis.report import describe
from cases import build
from cases.config import load_case
from cases.runner import material_options
from fem import solver as fem_solver
from fem.discretisation import Discretisation
from fem.errors import ConvergenceError
from fem.mesh import gauss_points
from fem.problem import SolverState
from fem.settings import Stepping

CASE = "biaxial-drained-rough"
# Material attributes to set, or "drop_load_stiffness", "newton" (NewtonSettings fields).
VARIANTS = {
    "baseline": {},
    "max-increment-0.01": {"max_increment": 0.01},
    "no-trust-region": {"newton": {"trust_radius": None}},
    "ls-tolerance-0.9": {"newton": {"line_search_tolerance": 0.9}},
    "no-load-stiffness": {"drop_load_stiffness": True},
    "rest-strategy": {"rest_tangent": "strategy"},
    "modified": {"strategy": "modified"},
    "elastic": {"strategy": "elastic"},
}


def load(overrides: list[str], preset: str | None = "quick"):
    """The rough case (``preset`` None: the paper size) on the in-process pool, with CLI-style overrides."""
    return load_case(CASE, preset=preset, overrides=['pool.kind="inprocess"', *overrides])


def make_material(case, n_gp: int, checkpoint: dict | None = None):
    options = {**material_options(case, n_gp), "pool": "inprocess", "workers": 1}
    if checkpoint is not None:
        options.update(states=(checkpoint["keys"], checkpoint["states"]), committed_F=checkpoint["committed_F"])
    return coupling.DemMaterial(case.rev_spec, n_gp, **options)


def print_attempts(recorder: Recorder, X: np.ndarray, start: int = 0) -> int:
    for attempt in recorder.attempts[start:]:
        print("\n".join(describe(recorder, attempt, X)), flush=True)
    return len(recorder.attempts)


def trace(args) -> None:
    case = load(args.set, None if args.preset == "none" else args.preset)
    mesh = build.make_mesh(case)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    X = gauss_points(mesh)
    material = make_material(case, mesh.n_gauss_points)
    recorder = Recorder(deadline=time.time() + 60 * args.minutes)
    printed = [0]

    def on_step(record, fields):
        keys, states = material.export_states()
        checkpoint = {"solver": fields.state.to_arrays(), "keys": keys, "states": states,
                      "committed_F": material.committed_F.copy(), "load_factor": record.load_factor}  # fmt: skip
        (out / f"step-{record.step}.pkl").write_bytes(pickle.dumps(checkpoint))
        printed[0] = print_attempts(recorder, X, printed[0])
        stats = material.stats.total
        print(f"== step {record.step} lam={record.load_factor:.4g} converged: {record.iterations} iterations, "
              f"{record.cuts} cut(s), floor {record.noise_floor}, {record.wall_time:.0f} s; "
              f"total REV runs {stats.runs}, DEM steps {stats.dem_steps}", flush=True)  # fmt: skip

    problem = build.problem(case, material, mesh)
    started = time.perf_counter()
    try:
        with recorder:
            fem_solver.solve(problem, case.stepping, case.newton, on_step=on_step, keep_fields=False)
    except (TimeLimit, ConvergenceError) as stop:
        print(f"== stopped: {stop}")
    finally:
        (out / "attempts.pkl").write_bytes(pickle.dumps((recorder.drop_load_stiffness, recorder.attempts)))
        print_attempts(recorder, X, printed[0])
        print(f"== {time.perf_counter() - started:.0f} s, REV runs {material.stats.total.runs}")
        material.close()


def read_attempts(path: Path) -> tuple[bool, list]:
    """(drop_load_stiffness, attempts) from an attempts.pkl (a bare list: load stiffness kept)."""
    data = pickle.loads(Path(path).read_bytes())
    return (False, data) if isinstance(data, list) else data


def report(args) -> None:
    """Print the attempts of DIR/attempts.pkl again (after a change of the report)."""
    case = load(args.set, None if args.preset == "none" else args.preset)
    mesh = build.make_mesh(case)
    drop, attempts = read_attempts(Path(args.out) / "attempts.pkl")
    recorder = Recorder(drop_load_stiffness=drop)
    recorder.attempts = attempts
    recorder.disc = Discretisation(build.problem(case, _Inert(), mesh))
    print_attempts(recorder, gauss_points(mesh))


class _Inert:
    """A stand-in Material for rebuilding the discretisation (never evaluated)."""

    def evaluate(self, F, tangent=True):
        raise RuntimeError("not evaluated")

    def commit(self):
        pass

    def revert(self):
        pass


def variants(args) -> None:
    case = load(args.set, None if args.preset == "none" else args.preset)
    mesh = build.make_mesh(case)
    X = gauss_points(mesh)
    checkpoint = pickle.loads((Path(args.out) / f"step-{args.step}.pkl").read_bytes())
    state = SolverState.from_arrays(checkpoint["solver"])
    target = state.load_factor + state.increment
    for name in args.only or list(VARIANTS):
        material = make_material(case, mesh.n_gauss_points, checkpoint)
        options = dict(VARIANTS[name])
        newton = replace(case.newton, **options.pop("newton", {}))
        recorder = Recorder(drop_load_stiffness=options.pop("drop_load_stiffness", False),
                            deadline=time.time() + 60 * args.minutes)  # fmt: skip
        for attribute, value in options.items():
            setattr(material, attribute, value)
        stepping = Stepping(n_steps=1, load_factors=(target,), min_increment=state.increment)
        start = replace(state, milestone=0)
        problem = build.problem(case, material, mesh)
        started, runs = time.perf_counter(), material.stats.total.runs
        print(f"#### variant {name}: step from lam={state.load_factor:.4g} to {target:.4g}", flush=True)
        try:
            with recorder:
                fem_solver.solve(problem, stepping, newton, start=start, keep_fields=False)
        except (TimeLimit, ConvergenceError) as stop:
            print(f"   stopped: {str(stop)[:200]}")
        (Path(args.out) / f"attempts-{name}.pkl").write_bytes(
            pickle.dumps((recorder.drop_load_stiffness, recorder.attempts))
        )
        print_attempts(recorder, X)
        stats = material.stats.total
        print(f"#### {name}: {time.perf_counter() - started:.0f} s, {stats.runs - runs} REV runs, "
              f"{stats.dem_steps} DEM steps", flush=True)  # fmt: skip
        material.close()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=("trace", "variants", "report"))
    parser.add_argument("--out", required=True)
    parser.add_argument("--minutes", type=float, default=25.0, help="wall-clock budget (per variant)")
    parser.add_argument("--step", type=int, default=1, help="variants: start from this converged step")
    parser.add_argument("--only", nargs="*", choices=tuple(VARIANTS), help="variants: run only these")
    parser.add_argument("--set", action="append", default=[], help="case override KEY=VALUE (as the CLI)")
    parser.add_argument("--preset", default="quick", help='case preset; "none" for the paper size (400 discs)')
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S",
                        stream=sys.stdout)  # fmt: skip
    logging.getLogger("fem.solver").setLevel(logging.DEBUG)
    {"trace": trace, "variants": variants, "report": report}[args.mode](args)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
