"""The life of a run folder: staged in ``OUT.partial``, locked, checked before a resume, published as ``OUT``.

A run writes into ``OUT.partial`` and renames it to ``OUT`` once complete, so ``OUT`` is never half
written; a run that fails or is killed leaves ``OUT.partial`` with its last checkpoint, and ``--resume``
continues it (bitwise identical to an uninterrupted run, see coupling.run) once the saved configuration is
found equivalent to the case's. An existing run folder ``OUT`` is refused unless the run is asked to replace
it (``--force``), and is then replaced only when the new run is published. A run that stopped before its
end (a step that could not converge) is published with a ``STOPPED`` file saying where and why.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import time
from pathlib import Path

from cases.config import CaseConfig, case_table
from cases.errors import RunFolderError
from cases.schema import table_of
from coupling.errors import RunFileError
from coupling.runfile import read_run

#: The resolved case of a run, in its folder (the case to resume, plot or inspect it with).
CONFIG = "config.toml"

logger = logging.getLogger(__name__)


def staging_dir(out: Path) -> Path:
    """Where the run into ``out`` is written until it is complete: ``OUT.partial`` beside it."""
    return out.with_name(out.name + ".partial")


def coupling_config(case: CaseConfig) -> dict:
    """What identifies a run's results (for resuming): the resolved case without output and, of the pool,
    only its seeding (results are bitwise equal whatever the pool and its number of workers, output settings
    change no number; one sample per Gauss point or the same sample everywhere are two different runs)."""
    table = case_table(case)
    table["pool"] = {"heterogeneous_seeds": table["pool"]["heterogeneous_seeds"]}
    del table["output"]
    if not case.selective.enabled:  # off is the run without it (coupling.selective), and an older run's config
        del table["selective"]
    return json.loads(json.dumps(table))


#: The file of a published run folder whose run stopped before its end: one line, where and why.
STOPPED = "STOPPED"
#: The names a run writes into its folder (a copied mesh file takes another).
RUN_FILES = frozenset({CONFIG, "run.h5", "run.log", "direct.h5", "fields.xdmf", "fields.h5", "history.csv", STOPPED})


class RunStopped(Exception):
    """A run that stopped before its end (a step that could not converge): its folder ``out`` is published
    with the converged steps, their figures and ``OUT/STOPPED`` (``reason``, one line)."""

    def __init__(self, out: Path, reason: str):
        super().__init__(f"{reason}; the converged steps are in {out} ({out / STOPPED})")
        self.out, self.reason = Path(out), reason


def check_out(out: Path, resume: bool, case: CaseConfig, force: bool = False) -> Path:
    """The staging folder of ``out`` once every check passed (nothing written yet); ``force``: a finished
    run folder ``out`` may be replaced."""
    stage = staging_dir(out)
    if force and resume:
        raise RunFolderError("--force with --resume: a resume continues OUT.partial and replaces nothing; give one")
    if out.exists() and (out / CONFIG).is_file() and not force and not resume:
        raise RunFolderError(f"--out {out} holds a finished run: replace it with --force, or choose another folder")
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
    checkpoint = read_run(stage / "run.h5").checkpoint
    return None if checkpoint is None else checkpoint.step


def _check_resumable(stage: Path, case: CaseConfig) -> None:
    """Refuse a resume of another configuration, naming the differing settings, before anything is loaded."""
    saved = saved_config(stage)
    differing = sorted(settings_differences(saved, coupling_config(case), defaults=default_tables(case)))
    if differing:
        shown = ", ".join(differing[:6]) + (f" and {len(differing) - 6} more" if len(differing) > 6 else "")
        raise RunFolderError(
            f"--resume: {stage} was run with other settings: {shown} differ; resume with the same ones"
        )


def saved_config(stage: Path) -> dict:
    """The configuration the run file in ``stage`` was started with."""
    try:
        return read_run(stage / "run.h5", checkpoint=False).config
    except RunFileError as error:
        raise RunFolderError(f"--resume: {error}") from None


def settings_differences(a, b, prefix: str = "", defaults=None) -> set[str]:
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
        out |= settings_differences(a.get(key, missing), b.get(key), f"{prefix}{key}.", defaults.get(key))
    return out


def default_tables(case: CaseConfig) -> dict:
    """The default values of the settings sections that have them, nested as in coupling_config."""
    return {
        "solver": {**table_of(type(case.newton)()), "stepping": table_of(type(case.stepping)(), skip=("n_steps",))},
        "tangent": table_of(type(case.tangent)()),
        "direct": table_of(type(case.direct)()),
        "pool": {"heterogeneous_seeds": type(case.pool)().heterogeneous_seeds},
        "material": table_of(type(case.material)()),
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


def clear_unfinished(stage: Path) -> None:
    """Remove what an unfinished run without a checkpoint left in ``stage`` (all but the lock file)."""
    leftovers = [child for child in stage.iterdir() if child.name != LOCK]
    if leftovers:
        logger.info("removing the unfinished run %s (no checkpoint, not resumed)", stage)
        for child in leftovers:
            shutil.rmtree(child) if child.is_dir() else child.unlink()


def publish(stage: Path, out: Path, stopped: str | None = None) -> None:
    """Rename the finished staging folder to ``out`` (replacing a previous finished run); its lock file goes
    first (the lock itself is held until the run returns). ``stopped``: why the run stopped before its end,
    written to ``OUT/STOPPED``."""
    if stopped is not None:
        (stage / STOPPED).write_text(stopped.rstrip() + "\n")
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
