"""Run one case into its own folder: config.toml, run.h5, direct.h5, XDMF, PNG figures, run.log.

Everything is checked (case, mesh, sets, boundary conditions, settings) before the folder exists. The
folder's life (staged as ``OUT.partial``, locked, resumed, published as ``OUT``) is cases.run_folder's.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import coupling
from cases import build, direct
from cases.config import CaseConfig, config_text
from cases.elastic import ElasticCheck
from cases.errors import CaseError, RunFolderError
from cases.gauss_points import GAUSS_FILE, element_fields, write_gauss_xdmf
from cases.mechanics import shear_strain
from cases.provenance import run_provenance
from cases.results import convergence, stabilised_steps
from cases.run_folder import (
    CONFIG,
    RUN_FILES,
    STOPPED,
    RunStopped,
    check_out,
    clear_unfinished,
    coupling_config,
    publish,
    run_lock,
    saved_config,
)
from coupling.errors import RunFileError
from coupling.history_table import HISTORY_CSV, write_history_csv
from coupling.run import finish_run, material_arguments, open_run, solve_run
from coupling.selective import SelectiveSettings, neighbours_of
from coupling.settings import DemSettings
from fem.errors import ConvergenceError
from fem.output import write_xdmf

logger = logging.getLogger(__name__)
LOG = "run.log"
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


class _RunLog(logging.FileHandler):
    """run.log's handler: a record it cannot write (a full disk) is dropped, not printed with a traceback
    (the console has the record; the run's own write fails with one line naming its file)."""

    def handleError(self, record) -> None:
        pass


@contextlib.contextmanager
def log_to(path: Path):
    """Send every log record of this process to ``path`` too (the run's run.log)."""
    handler = _RunLog(path, mode="a")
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
    force: bool = False,
    progress=None,
) -> Path:
    """Run ``case`` into ``out``; returns ``out``. Raises CaseError before anything is written.
    trust_states: resume from checkpoint states not signed by this user (see yade_rev.signing); force:
    replace a finished run folder ``out``; progress: called with a coupling.recorder.Progress after every
    saved step. A run that stops before its end is published with OUT/STOPPED and raises RunStopped."""
    if not str(out).strip() or Path(out).name in ("", ".", ".."):
        raise RunFolderError(f"--out {str(out)!r}: expected the path of a folder, e.g. runs/my-test")
    out = Path(out)
    _check_choices(case, direct_only, with_direct)
    mesh = build.prepare(case)  # every check first: nothing exists on disk yet
    _check_workers(case, mesh.n_gauss_points)
    stage = check_out(out, resume, case, force)
    options = (resume, direct_only, with_direct, plots, cache_dir, trust_states, progress)
    try:
        with run_lock(stage):
            stopped = _run_into(case, mesh, out, stage, *options)
    except OSError as error:  # a full disk, a folder removed under the run: one line naming the file
        where = error.filename2 or error.filename or stage  # filename2: a copy's destination
        reason = error.strerror or error
        raise RunFileError(f"{where}: {reason}; the run stopped ({stage} keeps what it wrote)") from None
    if stopped is not None:
        raise RunStopped(out, stopped)
    return out


def _check_choices(case: CaseConfig, direct_only: bool, with_direct: bool) -> None:
    """The run's options against each other and the case (before anything is read or written)."""
    if direct_only and not with_direct:
        raise CaseError("--direct-dem with --no-direct: the first runs only the direct DEM, the second skips it")
    if direct_only and case.direct.path == "none":
        raise CaseError(f"--direct-dem: case {case.name!r} has no direct-DEM path (direct.path = 'none')")
    if direct_only and case.material.kind != "dem":
        raise CaseError(f"--direct-dem with material.kind = {case.material.kind!r}: the direct DEM is the REVs'")


def _log_convergence(run, case: CaseConfig) -> None:
    """One line on how well the committed steps balance, and one on the stabilised steps when there are
    any (fem.NewtonSettings.stabilisation)."""
    balance = convergence(run, case.newton.residual_tolerance)
    if balance:
        logger.info(
            "committed steps: worst residual %.2e (tolerance %.0e), %d above the tolerance, largest "
            "stabilising share of a step's work %.2g %%", balance["worst_residual"], case.newton.residual_tolerance,
            balance["above_tolerance"], 100 * balance["stabilising_step_share"],
        )  # fmt: skip
    numbers = stabilised_steps(run)
    if numbers:
        logger.warning(
            "%d step(s) stabilised: stabilising force up to %.2e of the forces, the springs' work %.2g %% of "
            "the run's", numbers["stabilised"], numbers["stabilising_max"], 100 * numbers["stabilising_work_share"],
        )  # fmt: skip


def _run_into(case, mesh, out, stage, resume, direct_only, with_direct, plots, cache_dir, trust_states, progress):
    """The run itself, into ``stage``, published as ``out`` when finished (run_case holds the folder's lock);
    returns why the run stopped before its end, or None."""
    need_direct = (direct_only or with_direct) and case.direct.path != "none" and case.material.kind == "dem"
    if not resume:
        clear_unfinished(stage)
    started = time.perf_counter()
    stopped = None
    with log_to(stage / LOG):
        logger.info("case %s (%s) -> %s%s", case.name, case.source, out, " (resumed)" if resume else "")
        (stage / CONFIG).write_text(config_text(self_contained(case, stage)))
        if need_direct and not (resume and (stage / direct.FILE).is_file()):
            check_room(stage / direct.FILE, 1 << 18)  # a few records of 2 x 2 tensors
            direct.save(direct.run(case, cache_dir=cache_dir), stage)
        run = None
        if not direct_only:
            run = _two_scale(case, mesh, stage, resume=resume, cache_dir=cache_dir, trust_states=trust_states,
                             progress=progress)  # fmt: skip
            write_history_csv(stage / HISTORY_CSV, run)
            _write_xdmf(stage, run)
            stopped = stop_report(run)
        if plots:
            from cases.figures import plot_run  # matplotlib: loaded when a run draws, not by every importer

            for path in plot_run(stage, run=run):
                logger.info("figure %s", out / path.name)
        if stopped is not None:
            logger.warning("%s (published with %s)", stopped, STOPPED)
        logger.info("run finished in %.1f s", time.perf_counter() - started)
    publish(stage, out, stopped)
    return stopped


def self_contained(case: CaseConfig, stage: Path) -> CaseConfig:
    """``case`` with its mesh file copied into the run folder ``stage`` and ``mesh.file`` naming the copy,
    so that the folder's config.toml loads (and reruns) without the case's folder."""
    source = build.mesh_file(case)
    if source is None:
        return case
    name = source.name if source.name not in RUN_FILES else f"mesh-{source.name}"
    if (stage / name).resolve() != source.resolve():
        shutil.copyfile(source, stage / name)
    return replace(case, mesh=replace(case.mesh, file=name))


def stop_report(run) -> str | None:
    """One line on a run that stopped before its end (run.h5 status "stopped"), or None for a complete one."""
    if run is None or run.status == "complete":
        return None
    steps = run.column("step")
    lambdas = run.column("load_factor")
    reason = " ".join(str(run.message).split()) or run.status
    return f"the run stopped after step {int(steps[-1])} at load factor {float(lambdas[-1]):.4g} of 1: {reason}"


def dem_settings(case: CaseConfig, mesh=None) -> DemSettings:
    """The numerical settings of the case's coupling.DemMaterial: [tangent], and of [pool] dedupe, the drift
    floor and the settling; with [selective] enabled, its settings, each Gauss point's neighbours those of
    ``mesh`` (the case's own when not given)."""
    options = {} if case.tangent.max_dF is None else {"max_increment": case.tangent.max_dF}
    if case.selective.enabled:  # its neighbours (woken together) are the mesh's
        options["selective"] = selective_settings(case, build.make_mesh(case) if mesh is None else mesh)
    return DemSettings(
        tangent=case.tangent.kind,
        delta=case.tangent.delta,
        step_chord=case.tangent.step_chord,
        dedupe=case.pool.dedupe,
        drift_floor=case.pool.drift_floor,
        settle_drift=case.pool.settle_drift,
        settle_windows=case.pool.settle_windows,
        settle_when=case.pool.settle_when,
        **options,
    )


def pool_options(case: CaseConfig, n_gauss_points: int) -> dict:
    """The keyword arguments of coupling.DemMaterial that say where the case's REVs run (pool, workers) and
    from which samples they start (seeds, one per Gauss point with pool.heterogeneous_seeds)."""
    options = {"pool": case.pool.kind, "workers": case.pool.workers}
    if case.pool.heterogeneous_seeds:
        options["seeds"] = [case.rev_spec.seed + g for g in range(n_gauss_points)]
    return options


def make_material(
    case: CaseConfig, n_gauss_points: int, *, cache_dir=None, resume_from: Path | None = None, trust_states=False
):
    """The case's coupling.DemMaterial (restored from ``resume_from``'s checkpoint when given), or its
    elastic check (cases.elastic, ``material.kind = "elastic"``: no YADE)."""
    if case.material.kind == "elastic":
        return ElasticCheck(case, n_gauss_points)
    options = pool_options(case, n_gauss_points)
    if resume_from is not None:
        options.update(material_arguments(resume_from, trust=trust_states))
    return coupling.DemMaterial(case.rev_spec, n_gauss_points, dem_settings(case), cache_dir=cache_dir, **options)


def selective_settings(case: CaseConfig, mesh) -> SelectiveSettings:
    """The case's [selective] as coupling's settings, each Gauss point's neighbours those of ``mesh``."""
    per_element = mesh.n_gauss_points // len(mesh.elements)
    return SelectiveSettings(
        enabled=True,
        tolerance=float(case.selective.tolerance),
        verify_fraction=float(case.selective.verify_fraction),
        neighbours=neighbours_of(mesh.elements, per_element),
    )


def _two_scale(case: CaseConfig, mesh, stage: Path, *, resume: bool, cache_dir, trust_states=False, progress=None):
    """The FEM x DEM run into ``stage/run.h5``; returns its coupling.runfile.RunData (complete or stopped)."""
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
            # Resuming: run_folder.check_out found the saved configuration equivalent; the file keeps it.
            config=saved_config(stage) if resume else coupling_config(case),
            resume=resume,
            checkpoint_every=case.output.checkpoint_every,
        )
        _describe(recorder.data, mesh, case)
        recorder.progress = progress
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
            _log_convergence(recorder.data, case)
            return recorder.data
        _log_convergence(recorder.data, case)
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


def _describe(data, mesh, case: CaseConfig) -> None:
    """What run.h5 holds besides the results: the mesh's sets and where the run came from (a resumed run
    keeps its first provenance and adds one entry per resume)."""
    data.node_sets, data.edge_sets = dict(mesh.node_sets), dict(mesh.edge_sets)
    now = run_provenance(uses_yade=case.material.kind == "dem")
    if data.provenance:
        data.provenance.setdefault("resumed", []).append(now)
    else:
        data.provenance = now


def check_room(path: Path, nbytes: float) -> None:
    """Refuse to write about ``nbytes`` to ``path`` when its disk has less room (with a margin): HDF5 files
    written by other libraries (meshio's fields.h5, direct.h5) cannot fail cleanly when the disk fills up,
    HDF5's state is left corrupt and the process crashes; run.h5 is written by plain file I/O instead."""
    free = shutil.disk_usage(Path(path).parent).free
    if free < 1.25 * nbytes + (1 << 18):
        reason = f"not enough room on its disk (about {nbytes / 1e6:.1f} MB to write, {free / 1e6:.1f} MB free)"
        raise RunFileError(f"{path}: {reason}; the run stopped ({Path(path).parent} keeps what it wrote)")


def _series_bytes(n_t: int, n_nodes: int, n_elements: int, fields) -> float:
    """What fields.xdmf's heavy data take: the displacements (3 per node) and, per element and record, 9 values
    per tensor field and 1 per scalar field, in float64, and HDF5's half a kB a dataset (one per field and record)."""
    fields = list(fields)
    per_element = sum(9 if np.ndim(values) == 4 else 1 for values in fields)
    return 8.0 * n_t * (3 * n_nodes + per_element * n_elements) + 512.0 * n_t * (1 + len(fields))


def _write_xdmf(stage: Path, run) -> None:
    """The ParaView time series (fem.output.write_xdmf) of ``run`` (a coupling.runfile.RunData, in memory):
    u at the nodes; per element, the Gauss-point averages of the Cauchy stress, P, F, the shear strain,
    the micro fields and, for a selective run, ``active`` (the share of its points whose REV ran); and every
    one of them at its Gauss point in gauss.xdmf (cases.gauss_points)."""
    u, F = run.u, run.F
    if u is None or F is None:
        return
    fields = {"cauchy": run.cauchy, "P": run.P, "F": F, "shear_strain": shear_strain(F)}
    fields.update(run.micro_fields())
    if run.field("active") is not None:  # selective: the share of the element's points whose REV ran
        fields["active"] = run.field("active")
    fields = {name: values for name, values in fields.items() if values is not None}
    times = run.column("load_factor")
    averaged = element_fields(fields, len(run.elements))
    check_room(stage / "fields.h5", _series_bytes(len(times), len(run.nodes), len(run.elements), averaged.values()))
    write_xdmf(stage / "fields.xdmf", run.nodes, run.elements, run.element_type, times, u, averaged)
    logger.info("wrote %s (and fields.h5) for ParaView", stage / "fields.xdmf")
    write_gauss_xdmf(stage / GAUSS_FILE, run, fields)
