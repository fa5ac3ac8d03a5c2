"""The figures of ONE run folder (``python3 -m cases plot RUN_DIR``, and the end of every run).

Below the runner (cases.runner imports it); the paper's report over the four cases (cases.report)
sits above both. The figure of a run follows its direct-DEM path: Fig. 2 (oedometer), Fig. 3
(drained), Fig. 4 and the area check (undrained); a non-homogeneous run adds its Gauss-point maps.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cases import plots
from cases.config import CaseConfig, load_case
from cases.errors import CaseError
from cases.results import Curve, direct_curve, fem_curve

if TYPE_CHECKING:
    from coupling.runfile import RunData

CONFIG = "config.toml"


def run_case_of(folder: Path) -> CaseConfig:
    """The resolved case of a run folder (its config.toml)."""
    config = Path(folder) / CONFIG
    if not config.is_file():
        raise CaseError(f"{folder} is not a run folder: no {CONFIG}")
    return load_case(config)


def read_folder_run(folder: Path) -> RunData | None:
    """The run of a run folder (read once, without its REV states), or None when it has no run.h5."""
    from coupling.runfile import read_run

    path = Path(folder) / "run.h5"
    return read_run(path, checkpoint=False) if path.is_file() else None


def curves_of(
    folder: Path, case: CaseConfig | None = None, label: str | None = None, run: RunData | None = None
) -> dict[str, Curve]:
    """The FEM x DEM curve ('fem', when run.h5 exists; ``run`` if already read) and the direct-DEM one."""
    folder = Path(folder)
    case = case or run_case_of(folder)
    run = run if run is not None else read_folder_run(folder)
    out: dict[str, Curve] = {}
    if run is not None:
        out["fem"] = fem_curve(case, run, label or f"FEM x DEM ({case.name})")
    if (folder / "direct.h5").is_file():
        out["direct"] = direct_curve(folder / "direct.h5", case.sigma0, "direct DEM")
    return out


def _oedometer(folder: Path, title: str, curves: dict[str, Curve]) -> list[Path]:
    return [plots.fig2_oedometer(list(curves.values()), title, folder / "fig2-oedometer.png")]


def _drained(folder: Path, title: str, curves: dict[str, Curve]) -> list[Path]:
    return [plots.fig3_drained(list(curves.values()), title, folder / "fig3-drained.png")]


def _undrained(folder: Path, title: str, curves: dict[str, Curve]) -> list[Path]:
    written = [plots.fig4_undrained(list(curves.values()), title, folder / "fig4-undrained.png")]
    if "fem" in curves:
        written.append(plots.area_check([curves["fem"]], title, folder / "area.png"))
    return written


#: The figures of a run, by its direct-DEM path (a new path adds one function here).
FIGURES: dict[str, Callable[[Path, str, dict[str, Curve]], list[Path]]] = {
    "oedometer": _oedometer,
    "drained": _drained,
    "undrained": _undrained,
}


def plot_run(folder: Path, run: RunData | None = None) -> list[Path]:
    """Write the figures of one run folder (``run``: its run.h5, if already in memory); returns their paths."""
    folder = Path(folder)
    case = run_case_of(folder)
    run = run if run is not None else read_folder_run(folder)
    found = curves_of(folder, case, run=run)
    curves = {k: found[k] for k in ("fem", "direct") if k in found}  # FEM x DEM first
    if not curves:
        return []
    draw = FIGURES.get(case.direct.path)
    written = draw(folder, case.title(), curves) if draw is not None else []
    if "fem" in curves and not case.homogeneous:
        written.append(field_maps(folder, case, curves["fem"], run=run))
    return written


def field_maps(
    folder: Path, case: CaseConfig, curve: Curve, path: Path | None = None, run: RunData | None = None
) -> Path:
    """The Gauss-point maps of a run (shear strain, void ratio) at its field steps (default: mid and end)."""
    from cases.build import make_mesh

    run = run if run is not None else read_folder_run(folder)
    steps = list(case.output.field_steps) or [len(run.u) // 2, len(run.u) - 1]
    if case.output.field_strains:
        eps_a = np.asarray(curve.eps_a)
        steps = sorted({int(np.argmin(np.abs(eps_a - strain))) for strain in case.output.field_strains})
    path = path or Path(folder) / "fields.png"
    return plots.field_maps(make_mesh(case), run.u, run.F, run.void_ratio, steps, curve.eps_a, case.title(), path)
