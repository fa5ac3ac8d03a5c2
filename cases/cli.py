"""``python3 -m cases``: list, run, plot, compare, figures, batch, crosscheck, inspect and branch.

Bad input (unknown case or key, wrong type, inconsistent boundary conditions, a mesh file without
the named sets, an unusable output folder) prints one line ``cases: error: ...`` and exits with
status 2, before any run folder exists; a run that fails prints ``cases: run failed: ...`` and exits
with status 1; a run that stopped before its end (a step that could not converge; its folder is
published with OUT/STOPPED) prints ``cases: run stopped: ...`` and exits with status 3 (decided by the
error's class: :data:`ERRORS`); a run stopped by Ctrl-C or SIGTERM exits with status 130.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
from pathlib import Path

from cases import crosscheck, inspect_cli
from cases.config import POOLS
from cases.errors import CaseError
from cases.run_folder import RunStopped
from cases.sections import MATERIALS
from coupling.errors import CouplingError
from fem.errors import FemError
from yade_rev.errors import RevError

log = logging.getLogger("cases")


def _add_run(sub) -> None:
    r = sub.add_parser(
        "run",
        help="run one case into its own folder",
        description=(
            "Run one case (FEM x DEM, plus its direct-DEM reference) into --out: config.toml, run.h5, "
            "direct.h5, fields.xdmf/h5 for ParaView, PNG figures and run.log."
        ),
    )
    r.add_argument("case", metavar="NAME_OR_FILE", help="a case name (see `list`) or a .toml file")
    r.add_argument("--out", type=Path, help="run folder (default: runs/NAME)")
    r.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a case value, e.g. --set rev.n_discs=100 (repeatable; TOML values)",
    )
    r.add_argument("--preset", help="apply a [presets.NAME] table of the case file first (e.g. quick)")
    r.add_argument("--workers", type=int, help="number of worker processes (pool.workers)")
    r.add_argument(
        "--pool",
        choices=POOLS,
        help="worker pool (pool.kind); mpi: launch under mpiexec, rank 0 runs the FEM, the others the REVs",
    )
    r.add_argument("--resume", action="store_true", help="continue the interrupted run OUT.partial")
    r.add_argument("--direct-dem", action="store_true", help="run only the direct-DEM reference (YADE alone)")
    r.add_argument("--no-direct", action="store_true", help="skip the direct-DEM reference")
    r.add_argument("--force", action="store_true", help="replace the finished run folder --out (refused otherwise)")
    r.add_argument(
        "--material",
        choices=MATERIALS,
        help="material.kind; elastic: fem's elastic law at the consolidated stress instead of the REVs, no "
        "YADE: checks a mesh and its boundary conditions in a second",
    )
    r.add_argument(
        "--trust-states",
        action="store_true",
        help="resume from REV states signed by another user (a run folder handed to you); the scene checks stay",
    )


def _add_figures(sub) -> None:
    f = sub.add_parser(
        "figures",
        help="the paper's figures at the paper's sizes, with REPORT.md",
        description=(
            "Run (or reuse finished runs of) the four paper tests at the paper's sizes, "
            "draw Figs. 1-4 and the rough-platen field maps, and write REPORT.md."
        ),
    )
    f.add_argument("--out", type=Path, default=Path("runs/paper"))
    f.add_argument("--preset", help="a preset of every case (e.g. quick, for a fast check)")
    f.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    f.add_argument("--workers", type=int)


def _add_batch(sub) -> None:
    b = sub.add_parser(
        "batch",
        help="run a parameter table with yade-batch (ports on loopback)",
        description=(
            "Run TABLE (one line per run; columns: case, preset and dotted case "
            "overrides) with yade-batch; every port it opens is kept on 127.0.0.1."
        ),
    )
    b.add_argument("table", type=Path, metavar="TABLE")
    b.add_argument("--out", type=Path, default=Path("runs/batch"))
    b.add_argument("--jobs", "-j", type=int, default=1, help="simultaneous jobs (yade-batch -j)")
    b.add_argument("--job-threads", type=int, default=1, help="threads per job (yade-batch --job-threads)")
    b.add_argument("--lines", help="table lines to run, e.g. 2,4-5 (yade-batch --lines)")


def _prog() -> str:
    """The command's name as the user typed it: ``femxdem`` (the installed command) or ``python3 -m cases``."""
    return "femxdem" if Path(sys.argv[0]).name == "femxdem" else "python3 -m cases"


def _parser() -> argparse.ArgumentParser:
    description = "FEM x DEM cases: " + __doc__.splitlines()[0].split(": ", 1)[1]
    p = argparse.ArgumentParser(prog=_prog(), description=description)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("list", help="list the shipped case files", description="List the shipped case files.")
    _add_run(sub)
    pl = sub.add_parser(
        "plot",
        help="(re)draw the figures of a run folder",
        description="Draw the figures of a finished run folder into it.",
    )
    pl.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    pl.add_argument(
        "--gauss-point",
        type=int,
        metavar="N",
        help="draw only the force chains of Gauss point N's REV at the run's checkpoint (force-chains-gp-N.png)",
    )
    pl.add_argument(
        "--trust-states", action="store_true", help="read REV states signed by another user (with --gauss-point)"
    )
    cp = sub.add_parser(
        "compare",
        help="draw two or more run folders side by side",
        description=(
            "Curves of two or more run folders on one figure (with the first one's direct DEM) and their "
            "Gauss-point fields at one axial strain, on one colour scale (e.g. the same specimen on two meshes)."
        ),
    )
    cp.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR")
    cp.add_argument("--out", type=Path, required=True, help="folder for the figures")
    cp.add_argument("--strain", type=float, help="axial strain of the field maps (default: the largest all reached)")
    _add_figures(sub)
    _add_batch(sub)
    crosscheck.add_parser(sub)
    inspect_cli.add_parsers(sub)
    return p


#: What the CLI does with an error, by its class (the first that matches): the exit status and the
#: one line's prefix. Bad input (a case, an override, a folder) is status 2 before any run folder
#: exists; a run that started and failed (a dead worker, a REV that would not relax, a full disk)
#: is status 1, its unfinished folder OUT.partial keeping its last checkpoint for --resume; a run that
#: stopped before its end (a step that could not converge) is status 3, published as OUT with
#: OUT/STOPPED. Ctrl-C or SIGTERM is status 130 (cases.cli._run). Any other exception is a bug: its
#: traceback is shown.
ERRORS: tuple[tuple[type[BaseException], int, str], ...] = (
    (RunStopped, 3, "run stopped"),
    (CaseError, 2, "error"),
    (FemError, 1, "run failed"),
    (CouplingError, 1, "run failed"),
    (RevError, 1, "run failed"),
)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    try:
        return _dispatch(args)
    except KeyboardInterrupt:  # a second Ctrl-C during a run, or one outside it: at once, one line
        print("cases: interrupted at once (a run keeps OUT.partial with its last checkpoint)", file=sys.stderr)
        return 130
    except Exception as exc:
        for cls, status, what in ERRORS:
            if isinstance(exc, cls):
                name = "" if cls in (CaseError, RunStopped) else f"{type(exc).__name__}: "
                # A worker's traceback stays in run.h5's message and the run log: the line gives its error.
                text = str(exc).split("--- worker traceback ---")[0]
                print(f"cases: {what}: {name}{' '.join(text.split())}", file=sys.stderr)
                return status
        raise


def _run(args) -> int:
    """``run``: one case into its folder; SIGINT or SIGTERM stops it after the current step (status 130)."""
    from cases import config
    from cases.run_folder import staging_dir
    from cases.runner import run_case, with_pool, with_workers
    from coupling.errors import RunInterrupted
    from coupling.run import stop_on_signals

    overrides = [*args.overrides, *([f'material.kind="{args.material}"'] if args.material else [])]
    case = config.load_case(args.case, preset=args.preset, overrides=overrides)
    case = with_pool(with_workers(case, args.workers), args.pool)
    if case.pool.kind == "mpi":
        if case.material.kind != "dem":  # before the ranks wait for REVs that never come
            raise CaseError(f"--pool mpi with material.kind = {case.material.kind!r}: the elastic check has no REVs")
        from coupling import mpi

        if not mpi.start():
            return 0  # an MPI worker rank: it served its Gauss points until rank 0 closed the pool
    out = args.out or Path("runs") / case.name
    # Under MPI, rank 0's SIGTERM is coupling.mpi's (a rank that died): no graceful stop there.
    graceful = contextlib.nullcontext() if case.pool.kind == "mpi" else stop_on_signals()
    try:
        with graceful:
            done = run_case(
                case,
                out,
                resume=args.resume,
                direct_only=args.direct_dem,
                with_direct=not args.no_direct,
                trust_states=args.trust_states,
                force=args.force,
            )
    except RunInterrupted as stopped:
        print(f"cases: {stopped} ({staging_dir(out)})", file=sys.stderr)
        return 130
    except KeyboardInterrupt:  # the second Ctrl-C: at once, in the middle of a step
        print(f"cases: interrupted at once: {staging_dir(out)} keeps the last checkpoint (--resume)", file=sys.stderr)
        return 130
    print(f"run folder: {done}")
    for png in sorted(done.glob("*.png")):
        print(f"figure: {png}")
    return 0


def _dispatch(args) -> int:
    from cases import config

    if args.command == "list":
        for path in config.list_cases():
            case = config.load_case(path)
            print(f"{case.name:30s} {case.description}")
        return 0
    if args.command == "run":
        return _run(args)
    if args.command == "plot" and args.gauss_point is not None:
        from cases.force_chains import plot_gauss_point

        print(f"figure: {plot_gauss_point(args.run_dir, args.gauss_point, trust_states=args.trust_states)}")
        return 0
    if args.command == "plot":
        from cases.figures import plot_run

        for png in plot_run(args.run_dir):
            print(f"figure: {png}")
        return 0
    if args.command == "compare":
        from cases.figures import compare_runs

        if len(args.run_dirs) < 2:
            raise CaseError(f"compare needs two or more run folders, got {len(args.run_dirs)}")
        for png in compare_runs(args.run_dirs, args.out, args.strain):
            print(f"figure: {png}")
        return 0
    if args.command == "figures":
        from cases.report import figures

        report = figures(args.out, preset=args.preset, overrides=tuple(args.overrides), workers=args.workers)
        print(f"report: {report}")
        for png in sorted(report.parent.glob("*.png")):
            print(f"figure: {png}")
        return 0
    if args.command == "batch":
        from cases.batch import run_batch

        code = run_batch(args.table, args.out, jobs=args.jobs, job_threads=args.job_threads, lines=args.lines)
        print(f"batch folder: {args.out} (logs in {args.out / 'logs'})")
        return code
    if args.command == "crosscheck":
        s = crosscheck.compare(args.path, n_discs=args.discs, strain=args.strain, n_records=args.records,
                               out=args.out, coulomb=args.coulomb)  # fmt: skip
        print(f"largest stress difference {s['max_rel_stress']:.3%} of |sigma|; figures and table in {args.out}")
        return 0
    if args.command in ("inspect", "branch"):
        lines = inspect_cli.inspect(args) if args.command == "inspect" else inspect_cli.branch(args)
        print("\n".join(lines))
        return 0
    raise AssertionError(args.command)
