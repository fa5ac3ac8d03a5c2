"""Run one case into its own folder: config.toml, run.h5, direct.h5, XDMF, PNG figures, run.log.

Everything is checked (case, mesh, sets, boundary conditions, settings) before the folder exists.
A run writes into ``OUT.partial`` and renames it to ``OUT`` once complete, so ``OUT`` is never
half written; a run that fails or is killed leaves ``OUT.partial`` with its last checkpoint, and
``--resume`` continues it (bitwise identical to an uninterrupted run, see coupling.run).
An existing finished ``OUT`` is replaced only when the new run has completed.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import time
from dataclasses import replace
from pathlib import Path

from cases import build
from cases.config import CaseConfig, build_rev_spec, dumps, resolved_table
from cases.errors import CaseError, RunFolderError

logger = logging.getLogger(__name__)
CONFIG = "config.toml"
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
    """What identifies a run's results (for resuming): the resolved case without pool and output
    (results are bitwise equal whatever the number of workers, and output settings change no number)."""
    table = resolved_table(case)
    table.pop("pool", None)
    table.pop("output", None)
    return json.loads(json.dumps(table))


def with_workers(case: CaseConfig, workers: int | None) -> CaseConfig:
    if workers is None:
        return case
    if workers < 1:
        raise CaseError(f"--workers {workers}: expected a positive number")
    raw = dict(case.raw)
    raw["pool"] = {**raw.get("pool", {}), "workers": workers}
    return replace(case, pool=replace(case.pool, workers=workers), raw=raw)


def with_pool(case: CaseConfig, kind: str | None) -> CaseConfig:
    """``case`` with ``pool.kind`` replaced (``--pool``); the kind is checked by PoolConfig."""
    if kind is None:
        return case
    raw = dict(case.raw)
    raw["pool"] = {**raw.get("pool", {}), "kind": kind}
    return replace(case, pool=replace(case.pool, kind=kind), raw=raw)


def _check_out(out: Path, resume: bool) -> Path:
    stage = staging_dir(out)
    if resume:
        if not (stage / "run.h5").is_file():
            if (out / "run.h5").is_file():
                raise RunFolderError(f"--resume: {out} is a finished run; nothing to resume")
            raise RunFolderError(f"--resume: no interrupted run at {stage} (expected {stage / 'run.h5'})")
    elif out.exists() and not (out / CONFIG).is_file():
        raise RunFolderError(f"--out {out} exists and is not a run folder (no {CONFIG}): choose another folder")
    return stage


def run_case(
    case: CaseConfig,
    out: Path,
    *,
    resume: bool = False,
    direct_only: bool = False,
    with_direct: bool = True,
    plots: bool = True,
    cache_dir: Path | None = None,
) -> Path:
    """Run ``case`` into ``out``; returns ``out``. Raises CaseError before anything is written."""
    out = Path(out)
    mesh = build.prepare(case)  # every check first: nothing exists on disk yet
    build_rev_spec(case.rev)
    need_direct = (direct_only or with_direct) and case.direct.path != "none"
    if direct_only and case.direct.path == "none":
        raise CaseError(f"--direct-dem: case {case.name!r} has no direct-DEM path (direct.path = 'none')")
    if need_direct:
        try:
            from yade_rev import direct as _direct  # noqa: F401
        except ImportError as exc:
            raise CaseError(f"the direct-DEM reference needs yade_rev.direct, which is missing ({exc})") from exc
    stage = _check_out(out, resume)
    if stage.exists() and not resume:
        logger.info("removing the unfinished run %s (not resumed)", stage)
        shutil.rmtree(stage)
    stage.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    with log_to(stage / LOG):
        logger.info("case %s (%s) -> %s%s", case.name, case.source, out, " (resumed)" if resume else "")
        text = f"# resolved case: {case.source}" + (f", preset {case.preset!r}" if case.preset else "") + "\n"
        (stage / CONFIG).write_text(text + dumps(resolved_table(case)))
        from cases import direct

        if need_direct and not (resume and (stage / direct.FILE).is_file()):
            direct.save(direct.run(case, cache_dir=cache_dir), stage)
        if not direct_only:
            _two_scale(case, mesh, stage, resume=resume, cache_dir=cache_dir)
            _write_xdmf(stage, case)
        if plots:
            from cases.report import plot_run

            for path in plot_run(stage):
                logger.info("figure %s", out / path.name)
        logger.info("run finished in %.1f s", time.perf_counter() - started)
    _publish(stage, out)
    return out


def _publish(stage: Path, out: Path) -> None:
    """Rename the finished staging folder to ``out`` (replacing a previous finished run)."""
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{time.time_ns()}")
        out.rename(old)
    stage.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def make_material(case: CaseConfig, n_gauss_points: int, *, cache_dir=None, resume_from: Path | None = None):
    import coupling

    spec = build_rev_spec(case.rev)
    kwargs = {}
    if case.pool.heterogeneous_seeds:
        kwargs["seeds"] = [spec.seed + g for g in range(n_gauss_points)]
    if case.tangent.max_increment is not None:
        kwargs["max_increment"] = case.tangent.max_increment
    if resume_from is not None:
        from coupling.run import material_arguments

        kwargs.update(material_arguments(resume_from))
    return coupling.DemMaterial(
        spec,
        n_gauss_points,
        tangent=case.tangent.kind,
        delta=case.tangent.delta,
        pool=case.pool.kind,
        workers=case.pool.workers,
        dedupe=case.pool.dedupe,
        cache_dir=cache_dir,
        **kwargs,
    )


def _two_scale(case: CaseConfig, mesh, stage: Path, *, resume: bool, cache_dir) -> None:
    from coupling.run import run_two_scale
    from fem.errors import ConvergenceError

    material = make_material(
        case, mesh.n_gauss_points, cache_dir=cache_dir, resume_from=stage / "run.h5" if resume else None
    )
    try:
        problem = build.problem(case, material, mesh)
        try:
            output = run_two_scale(
                problem,
                build.stepping(case),
                build.newton(case),
                stage,
                checkpoint_every=case.output.checkpoint_every,
                resume=resume,
                config=coupling_config(case),
            )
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
            return
        total = output.material_stats["total"]
        logger.info(
            "FEM x DEM: %.1f s, %d REV runs (%d shared), %d DEM steps",
            output.wall_time,
            total["runs"],
            total["saved_runs"],
            total["dem_steps"],
        )
    finally:
        material.close()


def _write_xdmf(stage: Path, case: CaseConfig) -> None:
    """The ParaView time series (fem.output.write_xdmf): u at the nodes; per element, the Gauss-point
    averages of the Cauchy stress, F, the shear strain and the void ratio."""
    import numpy as np

    from cases.plots import shear_strain
    from cases.results import read_run
    from fem.output import write_xdmf
    from fem.solver import StepFields

    run = read_run(stage / "run.h5")
    if run.u is None or run.F is None or run.cauchy is None:
        return
    mesh = build.make_mesh(case)
    times = run.history.get("load_factor", np.arange(len(run.u)))
    steps = [
        # write_xdmf reads F, cauchy and u; P (not in RunData) is not written.
        StepFields(k, float(times[k]), run.F[k], run.cauchy[k], run.cauchy[k], run.u[k])
        for k in range(len(run.u))
    ]
    scalars = {"shear_strain": np.stack([shear_strain(F) for F in run.F])}
    if run.void_ratio is not None and np.ndim(run.void_ratio) == 2:
        scalars["void_ratio"] = np.asarray(run.void_ratio)
    write_xdmf(stage / "fields.xdmf", mesh, steps, gauss_scalars=scalars)
    logger.info("wrote %s (and fields.h5) for ParaView", stage / "fields.xdmf")
