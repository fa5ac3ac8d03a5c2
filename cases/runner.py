"""Run one case into its own folder: config.toml, run.h5, direct.h5, XDMF, PNG figures, run.log.

Everything is checked (case, mesh, sets, boundary conditions, settings) before the folder exists.
A run writes into ``OUT.partial`` and renames it to ``OUT`` once complete, so ``OUT`` is never
half written; a run that fails or is killed leaves ``OUT.partial`` with its last checkpoint, and
``--resume`` continues it (bitwise identical to an uninterrupted run, see coupling.run).
An existing finished ``OUT`` is replaced only when the new run has completed.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import time
from dataclasses import replace
from pathlib import Path

from cases import build, direct
from cases.config import CaseConfig, case_table, config_text
from cases.errors import CaseError, RunFolderError
from cases.figures import CONFIG, plot_run
from cases.results import stabilised_steps

logger = logging.getLogger(__name__)
LOG = "run.log"
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def staging_dir(out: Path) -> Path:
    return out.with_name(out.name + ".partial")


@contextlib.contextmanager
def log_to(path: Path):
    """Send every log record of this process to ``path`` too (the run's run.log)."""
    handler = logging.FileHandler(path, mode="a")
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    handler.setLevel(logging.INFO)
    root = logging.getLogger()
    previous = root.level
    if root.level > logging.INFO or root.level == logging.NOTSET:
        root.setLevel(logging.INFO)
    root.addHandler(handler)
    try:
        yield
    finally:
        root.removeHandler(handler)
        handler.close()
        root.setLevel(previous)


def coupling_config(case: CaseConfig) -> dict:
    """What identifies a run's results (for resuming): the resolved case without output and, of the pool,
    only its seeding (results are bitwise equal whatever the pool and its number of workers, output settings
    change no number; one sample per Gauss point or the same sample everywhere are two different runs)."""
    table = case_table(case)
    table["pool"] = {"heterogeneous_seeds": table["pool"]["heterogeneous_seeds"]}
    del table["output"]
    return json.loads(json.dumps(table))


def with_workers(case: CaseConfig, workers: int | None) -> CaseConfig:
    if workers is None:
        return case
    if workers < 1:
        raise CaseError(f"--workers {workers}: expected a positive number")
    return replace(case, pool=replace(case.pool, workers=workers))


def _check_workers(case: CaseConfig, n_gauss_points: int) -> None:
    """A local pool's workers: at most one per Gauss point and per core (more only wait, or fight for cores)."""
    workers = case.pool.workers
    if workers is None or case.pool.kind == "mpi":
        return
    cores = os.cpu_count() or 1
    if workers > min(n_gauss_points, cores):
        raise CaseError(
            f"--workers {workers} (pool.workers): expected at most {min(n_gauss_points, cores)} "
            f"(this case has {n_gauss_points} Gauss points, this machine {cores} cores)"
        )


def with_pool(case: CaseConfig, kind: str | None) -> CaseConfig:
    """``case`` with ``pool.kind`` replaced (``--pool``); the kind is checked by PoolConfig."""
    if kind is None:
        return case
    return replace(case, pool=replace(case.pool, kind=kind))


def _check_out(out: Path, resume: bool, case: CaseConfig) -> Path:
    """The staging folder of ``out`` once every check passed (nothing written yet)."""
    stage = staging_dir(out)
    if resume:
        if not (stage / "run.h5").is_file():
            if (out / "run.h5").is_file():
                raise RunFolderError(f"--resume: {out} is a finished run; nothing to resume")
            raise RunFolderError(f"--resume: no interrupted run at {stage} (expected {stage / 'run.h5'})")
        _check_resumable(stage, case)
    elif out.exists() and not (out / CONFIG).is_file():
        raise RunFolderError(f"--out {out} exists and is not a run folder (no {CONFIG}): choose another folder")
    elif (stage / "run.h5").is_file() and _checkpoint_step(stage) is not None:
        raise RunFolderError(
            f"{stage} holds an interrupted run checkpointed at step {_checkpoint_step(stage)}: continue it with "
            "--resume, or remove that folder to start again"
        )
    return stage


def _checkpoint_step(stage: Path) -> int | None:
    from coupling.runfile import read_run

    checkpoint = read_run(stage / "run.h5").checkpoint
    return None if checkpoint is None else checkpoint.step


def _check_resumable(stage: Path, case: CaseConfig) -> None:
    """Refuse a resume of another configuration, naming the differing settings, before anything is loaded."""
    saved = _saved_config(stage)
    differing = sorted(_differences(saved, coupling_config(case), defaults=_default_tables(case)))
    if differing:
        shown = ", ".join(differing[:6]) + (f" and {len(differing) - 6} more" if len(differing) > 6 else "")
        raise RunFolderError(
            f"--resume: {stage} was run with other settings: {shown} differ; resume with the same ones"
        )


def _saved_config(stage: Path) -> dict:
    """The configuration the run file in ``stage`` was started with."""
    from coupling.errors import RunFileError
    from coupling.runfile import read_run

    try:
        return read_run(stage / "run.h5", checkpoint=False).config
    except RunFileError as error:
        raise RunFolderError(f"--resume: {error}") from None


def _differences(a, b, prefix: str = "", defaults=None) -> set[str]:
    """Dotted keys whose values differ between two nested tables (a: the saved one). A key the saved table
    lacks is no difference when b holds its default (``defaults``, same nesting): a setting added since the
    run started, at the value that keeps the behaviour the run had."""
    if not (isinstance(a, dict) and isinstance(b, dict)):
        return set() if a == b else {prefix.rstrip(".") or "(the whole configuration)"}
    defaults = defaults if isinstance(defaults, dict) else {}
    out = set()
    for key in set(a) | set(b):
        if key not in a and key in defaults and b.get(key) == defaults[key]:
            continue
        missing = {} if key not in a and isinstance(b.get(key), dict) else None  # a whole section added
        out |= _differences(a.get(key, missing), b.get(key), f"{prefix}{key}.", defaults.get(key))
    return out


def _default_tables(case: CaseConfig) -> dict:
    """The default values of the settings sections that have them, nested as in coupling_config."""
    from cases.schema import table_of

    return {
        "solver": {**table_of(type(case.newton)()), "stepping": table_of(type(case.stepping)(), skip=("n_steps",))},
        "tangent": table_of(type(case.tangent)()),
        "direct": table_of(type(case.direct)()),
        "pool": {"heterogeneous_seeds": type(case.pool)().heterogeneous_seeds},
    }


#: The lock file of a run in its staging folder (removed just before the folder is published).
LOCK = ".lock"


@contextlib.contextmanager
def run_lock(stage: Path):
    """One run per folder: an exclusive lock on ``OUT.partial/.lock`` (the folder is created), released by the
    kernel when the process ends however it ends; a second run into the same folder is refused with one line."""
    path = stage / LOCK
    try:
        stage.mkdir(parents=True, exist_ok=True)
        handle = open(path, "a+")
    except OSError as error:
        raise RunFolderError(f"--out {stage.with_suffix('')}: cannot create {path} ({error.strerror})") from None
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "?"
            out = stage.with_suffix("")
            raise RunFolderError(f"--out {out}: another run (pid {holder}) is writing into it") from None
        handle.seek(0)
        handle.truncate()
        handle.write(str(os.getpid()))
        handle.flush()
        yield
    finally:
        handle.close()


def run_case(
    case: CaseConfig,
    out: Path,
    *,
    resume: bool = False,
    direct_only: bool = False,
    with_direct: bool = True,
    plots: bool = True,
    cache_dir: Path | None = None,
    trust_states: bool = False,
) -> Path:
    """Run ``case`` into ``out``; returns ``out``. Raises CaseError before anything is written.
    trust_states: resume from checkpoint states not signed by this user (see yade_rev.state)."""
    if not str(out).strip() or Path(out).name in ("", ".", ".."):
        raise RunFolderError(f"--out {str(out)!r}: expected the path of a folder, e.g. runs/my-test")
    out = Path(out)
    mesh = build.prepare(case)  # every check first: nothing exists on disk yet
    _check_workers(case, mesh.n_gauss_points)
    if direct_only and case.direct.path == "none":
        raise CaseError(f"--direct-dem: case {case.name!r} has no direct-DEM path (direct.path = 'none')")
    stage = _check_out(out, resume, case)
    with run_lock(stage):
        _run_into(case, mesh, out, stage, resume, direct_only, with_direct, plots, cache_dir, trust_states)
    return out


def _log_stabilised(run) -> None:
    """One line on the run's stabilised steps, when it has any (fem.NewtonSettings.stabilisation)."""
    numbers = stabilised_steps(run)
    if numbers:
        logger.warning(
            "%d step(s) stabilised: stabilising force up to %.2e of the forces, the springs' work %.2g %% of "
            "the run's", numbers["stabilised"], numbers["stabilising_max"], 100 * numbers["stabilising_work_share"],
        )  # fmt: skip


def _run_into(case, mesh, out, stage, resume, direct_only, with_direct, plots, cache_dir, trust_states) -> None:
    """The run itself, into ``stage``, published as ``out`` when finished (run_case holds the folder's lock)."""
    need_direct = (direct_only or with_direct) and case.direct.path != "none"
    leftovers = [child for child in stage.iterdir() if child.name != LOCK] if not resume else []
    if leftovers:
        logger.info("removing the unfinished run %s (no checkpoint, not resumed)", stage)
        for child in leftovers:
            shutil.rmtree(child) if child.is_dir() else child.unlink()
    started = time.perf_counter()
    with log_to(stage / LOG):
        logger.info("case %s (%s) -> %s%s", case.name, case.source, out, " (resumed)" if resume else "")
        (stage / CONFIG).write_text(config_text(case))
        if need_direct and not (resume and (stage / direct.FILE).is_file()):
            direct.save(direct.run(case, cache_dir=cache_dir), stage)
        run = None
        if not direct_only:
            run = _two_scale(case, mesh, stage, resume=resume, cache_dir=cache_dir, trust_states=trust_states)
            _write_xdmf(stage, run)
        if plots:
            for path in plot_run(stage, run=run):
                logger.info("figure %s", out / path.name)
        logger.info("run finished in %.1f s", time.perf_counter() - started)
    _publish(stage, out)


def _publish(stage: Path, out: Path) -> None:
    """Rename the finished staging folder to ``out`` (replacing a previous finished run); its lock file goes
    first (the lock itself is held until run_case returns)."""
    (stage / LOCK).unlink(missing_ok=True)
    for leftover in stage.glob(".*.tmp"):  # a killed writer's temporary (coupling.runfile writes atomically)
        leftover.unlink(missing_ok=True)
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{time.time_ns()}")
        out.rename(old)
    stage.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def material_options(case: CaseConfig, n_gauss_points: int) -> dict:
    """The keyword arguments of coupling.DemMaterial a case asks for (besides spec, cache and resume)."""
    options = {
        "tangent": case.tangent.kind,
        "delta": case.tangent.delta,
        "pool": case.pool.kind,
        "workers": case.pool.workers,
        "dedupe": case.pool.dedupe,
    }
    if case.pool.heterogeneous_seeds:
        options["seeds"] = [case.rev_spec.seed + g for g in range(n_gauss_points)]
    if case.tangent.max_dF is not None:
        options["max_increment"] = case.tangent.max_dF
    if case.tangent.step_chord:
        options["step_chord"] = True
    if case.newton.floor_acceptance is not None and not case.rev_spec.quasi_static.relaxes:
        options["drift_floor"] = True  # the floor floor_acceptance reads, for REVs that do not relax
    if case.pool.settle_drift > 0:
        options["settle_drift"] = case.pool.settle_drift
        options["settle_windows"] = case.pool.settle_windows
    return options


def make_material(
    case: CaseConfig, n_gauss_points: int, *, cache_dir=None, resume_from: Path | None = None, trust_states=False
):
    """The case's coupling.DemMaterial (restored from ``resume_from``'s checkpoint when given)."""
    import coupling

    options = material_options(case, n_gauss_points)
    if resume_from is not None:
        from coupling.run import material_arguments

        options.update(material_arguments(resume_from, trust=trust_states))
    return coupling.DemMaterial(case.rev_spec, n_gauss_points, cache_dir=cache_dir, **options)


def _two_scale(case: CaseConfig, mesh, stage: Path, *, resume: bool, cache_dir, trust_states: bool = False):
    """The FEM x DEM run into ``stage/run.h5``; returns its coupling.runfile.RunData (complete or stopped)."""
    from coupling.run import finish_run, open_run, solve_run
    from fem.errors import ConvergenceError

    material = make_material(
        case,
        mesh.n_gauss_points,
        cache_dir=cache_dir,
        resume_from=stage / "run.h5" if resume else None,
        trust_states=trust_states,
    )
    try:
        problem = build.problem(case, material, mesh)
        recorder, start = open_run(
            problem,
            stage,
            # Resuming: _check_resumable found the saved configuration equivalent; the file keeps it.
            config=_saved_config(stage) if resume else coupling_config(case),
            resume=resume,
            checkpoint_every=case.output.checkpoint_every,
        )
        try:
            result = solve_run(recorder, problem, case.stepping, case.newton, start)
        except ConvergenceError as error:
            # A granular sample past its peak may lose the unique, homogeneous solution: keep what
            # converged (run.h5 says status "stopped", with the reason) and draw it.
            state = error.last_state
            logger.warning(
                "FEM x DEM stopped after step %d (load factor %.4g): %s; the converged steps are kept",
                getattr(state, "step", -1),
                getattr(state, "load_factor", float("nan")),
                error,
            )
            _log_stabilised(recorder.data)
            return recorder.data
        _log_stabilised(recorder.data)
        output = finish_run(recorder, result)
        total = output.material_stats["total"]
        logger.info(
            "FEM x DEM: %.1f s, %d REV runs (%d shared), %d DEM steps",
            output.wall_time,
            total["runs"],
            total["saved_runs"],
            total["dem_steps"],
        )
        return output.data
    finally:
        material.close()


def _write_xdmf(stage: Path, run) -> None:
    """The ParaView time series (fem.output.write_xdmf) of ``run`` (a coupling.runfile.RunData, in memory):
    u at the nodes; per element, the Gauss-point averages of the Cauchy stress, P, F, the shear strain
    and the void ratio."""
    import numpy as np

    from cases.mechanics import shear_strain
    from fem.output import write_xdmf

    u, F = run.u, run.F
    if u is None or F is None:
        return
    fields = {"cauchy": run.cauchy, "P": run.P, "F": F, "shear_strain": shear_strain(F)}
    if run.void_ratio is not None and np.ndim(run.void_ratio) == 2:
        fields["void_ratio"] = run.void_ratio
    fields = {name: values for name, values in fields.items() if values is not None}
    times = run.column("load_factor")
    write_xdmf(stage / "fields.xdmf", run.nodes, run.elements, run.element_type, times, u, fields)
    logger.info("wrote %s (and fields.h5) for ParaView", stage / "fields.xdmf")
