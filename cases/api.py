"""The Python API in one place: load or build a case, run it with a progress callback, read a run folder.

    from cases import api

    case = api.load_case("oedometer", preset="quick", overrides=["loading.n_steps=2"])
    folder = api.run(case, "runs/mine", progress=lambda p: print(p.step, p.load_factor))
    print(folder.status, folder.curves()["fem"].syy)

Everything here is also reachable in its own module (cases.config, cases.runner, cases.figures,
coupling.runfile); this module names what a script needs and keeps the CLI's behaviour: the same checks
before anything is written, the same run folder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cases import config
from cases.config import CaseConfig, load_case
from cases.errors import CaseError
from cases.figures import CONFIG, plot_run, read_folder_run, run_case_of
from cases.run_folder import STOPPED, RunStopped
from cases.runner import run_case, with_pool, with_workers
from cases.schema import merged

if TYPE_CHECKING:
    from coupling.recorder import Progress
    from coupling.runfile import RunData

__all__ = [
    "CaseConfig",
    "CaseError",
    "RunFolder",
    "case_from_table",
    "load_case",
    "plot_run",
    "read_folder",
    "run",
    "with_pool",
    "with_workers",
]


def case_from_table(table: dict, *, folder: str | Path = ".") -> CaseConfig:
    """A case built from a table with the layout of a case file (``base`` a file in ``folder``; a relative
    ``mesh.file`` is found from ``folder``)."""
    data = dict(table)
    base = data.pop("base", None)
    if base is not None:
        found = next((p for p in (Path(folder) / base, config.CASES_DIR / base) if p.is_file()), None)
        if found is None:
            raise CaseError(f"base = {base!r}: no such file in {folder} or {config.CASES_DIR}")
        data = merged(config.read_table(found), data)
    data.pop("presets", None)
    return config.validate(data, source=str(Path(folder) / "<table>"))


@dataclass(frozen=True)
class RunFolder:
    """A run folder read back: its ``case`` (config.toml), its ``run`` (run.h5, without the REV states;
    None for a direct-DEM-only folder), its ``status`` (run.h5's: complete, stopped, ...; "direct only")
    and ``stopped`` (the STOPPED line of a run that stopped before its end, else None)."""

    path: Path
    case: CaseConfig
    run: RunData | None
    status: str
    stopped: str | None

    @property
    def provenance(self) -> dict:
        """Where the run came from (commit, versions, command line, host, start time), {} for older files."""
        return {} if self.run is None else dict(self.run.provenance)

    def curves(self) -> dict:
        """The macroscopic curves (cases.results.Curve): "fem" and, when recorded, "direct" (and "twin")."""
        from cases.figures import curves_of

        return curves_of(self.path, self.case, run=self.run)

    def mesh(self):
        """The fem mesh the run was solved on, from run.h5 (the case's mesh file is not needed)."""
        from cases.results import run_mesh

        return run_mesh(self.case, self.run)

    def history(self) -> dict:
        """run.h5's history as named columns, one row per record (the columns of history.csv)."""
        from coupling.history_table import history_columns

        return {} if self.run is None else history_columns(self.run)


def read_folder(path: str | Path) -> RunFolder:
    """Read a finished run folder (raises CaseError when ``path`` is not one)."""
    path = Path(path)
    if not (path / CONFIG).is_file():
        raise CaseError(f"{path} is not a run folder: no {CONFIG}")
    data = read_folder_run(path)
    stopped = (path / STOPPED).read_text().strip() if (path / STOPPED).is_file() else None
    status = "direct only" if data is None else data.status
    return RunFolder(path, run_case_of(path), data, status, stopped)


def run(
    case: CaseConfig | str,
    out: str | Path,
    *,
    progress: Callable[[Progress], None] | None = None,
    force: bool = False,
    **options,
) -> RunFolder:
    """Run ``case`` (a CaseConfig, or a name or file for :func:`load_case`) into ``out`` and read it back.

    progress: called after every converged, saved step with a coupling.recorder.Progress (step,
    load_factor, iterations, elapsed, remaining); force: replace a finished folder ``out``; options:
    those of cases.runner.run_case (resume, direct_only, with_direct, plots, cache_dir, trust_states).
    A run that stops before its end returns its folder (``status`` "stopped", ``stopped`` why) where the
    command line exits with status 3; bad input raises CaseError before anything is written."""
    if not isinstance(case, CaseConfig):
        case = load_case(case)
    try:
        run_case(case, Path(out), force=force, progress=progress, **options)
    except RunStopped:
        pass
    return read_folder(out)
