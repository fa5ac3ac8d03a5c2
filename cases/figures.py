"""The figures of ONE run folder (``python3 -m cases plot RUN_DIR``, and the end of every run).

Below the runner (cases.runner imports it); the paper's report over the four cases (cases.report)
sits above both. The figure of a run follows its direct-DEM path: Fig. 2 (oedometer), Fig. 3
(drained), Fig. 4 and the area check (undrained); a non-homogeneous run adds its Gauss-point maps.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cases import bvp_plots, plots
from cases.band import run_band
from cases.config import CaseConfig, load_case
from cases.direct import FILE as DIRECT_FILE
from cases.direct import TWIN_FILE
from cases.errors import CaseError
from cases.results import Curve, direct_curve, fem_curve, run_mesh
from cases.run_folder import CONFIG

if TYPE_CHECKING:
    from coupling.runfile import RunData


def run_case_of(folder: Path) -> CaseConfig:
    """The resolved case of a run folder (its config.toml; one written before the solver presets read as it ran)."""
    config = Path(folder) / CONFIG
    if not config.is_file():
        raise CaseError(f"{folder} is not a run folder: no {CONFIG}")
    return load_case(config, overrides=before_presets(tomllib.loads(config.read_text())))


def written_with_a_preset(table: dict) -> bool:
    """Whether a run folder's config.toml (its table) was written with the solver presets: it names one."""
    return "preset" in table.get("solver", {})


def before_presets(table: dict) -> list[str]:
    """The overrides that give a config.toml written before the solver presets (no solver.preset) the meaning
    it had: settling before every step, and the drift floor wherever the floor's acceptance was set."""
    if written_with_a_preset(table):
        return []
    solver, pool = table.get("solver", {}), table.get("pool", {})
    overrides = ['pool.settle_when="step"']
    if "drift_floor" not in pool and ("floor_acceptance" in solver or "floor_multiple" in solver):
        overrides.append("pool.drift_floor=true")
    return overrides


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
    if (folder / DIRECT_FILE).is_file():
        out["direct"] = direct_curve(folder / DIRECT_FILE, case.sigma0, "direct DEM")
    if (folder / TWIN_FILE).is_file():
        out["twin"] = direct_curve(folder / TWIN_FILE, case.sigma0, "direct DEM, relaxed at every step")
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
    if case.loading.kind is not None:  # a footing or a wall: its load-displacement curve, not an element test's
        return bvp_plots.plot_run(folder, case, run)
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
    run = run if run is not None else read_folder_run(folder)
    steps = list(case.output.field_steps) or [len(run.u) // 2, len(run.u) - 1]
    if case.output.field_strains:
        eps_a = np.asarray(curve.eps_a)
        steps = sorted({int(np.argmin(np.abs(eps_a - strain))) for strain in case.output.field_strains})
    path = path or Path(folder) / "fields.png"
    void = run.void_ratio if run.void_ratio is not None and np.isfinite(run.void_ratio).any() else None  # elastic: none
    return plots.field_maps(run_mesh(case, run), run.u, run.F, void, steps, curve.eps_a, case.title(), path)


def compare_runs(folders: list[Path], out: Path, strain: float | None = None) -> list[Path]:
    """Two or more run folders side by side (``python3 -m cases compare``): their curves (with the first
    folder's direct DEM) and their Gauss-point fields at the record nearest ``strain`` (default: the
    largest axial strain every run reached), one colour scale per field, each panel's title with the run's
    band width past its peak where one is measured (cases.band); into ``out``. Footing or wall runs: their
    load curves beside the closed form instead, ``strain`` a value of that figure's x axis (cases.bvp_plots)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for folder in folders:
        case, run = run_case_of(folder), read_folder_run(folder)
        if run is None:
            raise CaseError(f"{folder} holds no run.h5 to compare")
        runs.append((folder, case, run))
    if len({case.loading.kind is None for _, case, _ in runs}) > 1:
        raise CaseError("compare: element tests and footing or wall runs cannot share one figure")
    if runs[0][1].loading.kind is not None:  # footings or walls: their load curves, the mesh told by its size
        labelled = [(f"{Path(f).name} ({len(r.elements)} {r.element_type})", c, r) for f, c, r in runs]
        direct_file = Path(folders[0]) / DIRECT_FILE
        return bvp_plots.compare_runs(labelled, direct_file if direct_file.is_file() else None, out, strain)
    entries = []
    for folder, case, run in runs:
        label = f"{Path(folder).name} ({case.mesh.nx}x{case.mesh.ny} {case.mesh.element})"
        entries.append((case, run, curves_of(folder, case, label, run)))
    curves = [curve["fem"] for _, _, curve in entries]
    at = strain if strain is not None else min(float(np.max(c.eps_a)) for c in curves)
    if "direct" in entries[0][2]:
        curves.append(entries[0][2]["direct"])
    draw = FIGURES[entries[0][0].direct.path]  # the figure of the first run's kind (Fig. 3 for drained)
    written = draw(out, "compared runs", {c.label: c for c in curves})
    panels = []
    for case, run, curve in entries:
        fem = curve["fem"]
        step = int(np.argmin(np.abs(fem.eps_a - at)))
        void = None if run.void_ratio is None else run.void_ratio[step]
        base = None if run.void_ratio is None or len(run.void_ratio) < 2 else run.void_ratio[1]
        band = run_band(case, run, fem).width
        measured = "" if band is None else f", band {band:.2g} wide"
        title = f"{fem.label}\n$\\varepsilon_a$ = {fem.eps_a[step]:.4f}{measured}"
        panels.append(plots.FieldPanel(title, run_mesh(case, run), run.u[step], run.F[step], void, base))
    written.append(plots.field_grid(panels, f"Gauss-point fields at eps_a = {at:.4f}", out / "compare-fields.png"))
    return written
