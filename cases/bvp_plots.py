"""The figures of a footing or wall run folder: the load-displacement curve beside its closed-form limit
(cases.bvp), with the measured peak over it printed, and the Gauss-point fields at chosen displacements.

``output.field_strains`` of such a case are values of the figure's x axis (settlement / B, wall displacement
/ H): the fields are drawn at the converged record nearest each (default: the middle and the last record).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from cases import bvp, plots
from cases.build import make_mesh
from cases.errors import CaseError
from cases.results import run_mesh

if TYPE_CHECKING:
    from coupling.runfile import RunData

logger = logging.getLogger(__name__)
#: The figure files, by kind.
FILES = {"footing": "load-settlement.png", "wall": "wall-pressure.png"}
LINE_STYLES = {"peak": "--", "critical state": ":"}


COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown")


def load_figure(case, curves: dict[str, bvp.LoadCurve], found: list[bvp.Limit], path: Path) -> Path:
    """Mean pressure / q0 against displacement / reference length of each of ``curves`` (label -> curve, one
    kind), the closed-form limits as horizontal lines and the ratios of each measured peak to them printed
    over the axes."""
    kind = next(iter(curves.values())).kind
    x_label, y_label, name = bvp.AXES[kind]
    fig, ax = plt.subplots(figsize=plots.SIZE_ONE, layout="constrained")
    for (label, curve), colour in zip(curves.items(), COLOURS * len(curves), strict=False):
        ax.plot(curve.displacement, curve.pressure, color=colour, marker=".", ms=4, label=label)
    for limit in found:
        ax.axhline(
            limit.value, color="black", ls=LINE_STYLES.get(limit.label, "-."), lw=1,
            label=f"{name}, {limit.label} phi = {np.degrees(limit.phi):.1f} deg",
        )  # fmt: skip
    ax.set(xlabel=f"{x_label} (-)", ylabel=f"{y_label} (-)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, loc="lower right")
    lines = []
    for label, curve in curves.items():
        peak, _ = curve.peak()
        if len(curves) == 1:
            lines += [f"peak {peak:.3f} q0", *(f"peak / ({limit.label} {name}) = {limit.ratio:.3f}" for limit in found)]
        else:
            ratios = ", ".join(f"{peak / limit.value:.3f} ({limit.label})" for limit in found)
            lines.append(f"{label}: peak {peak:.3f} q0" + (f", / {name}: {ratios}" if ratios else ""))
    ax.set_title("\n".join(lines), fontsize=8)
    plots._title(fig, case.title())
    return plots._save(fig, path)


def field_records(case, curve: bvp.LoadCurve) -> list[int]:
    """The records whose fields are drawn: output.field_steps, or those nearest output.field_strains (as
    values of the x axis), or the middle and the last."""
    n = len(curve.displacement)
    if case.output.field_steps:
        return sorted({min(int(s), n - 1) for s in case.output.field_steps})
    if case.output.field_strains:
        return sorted({int(np.argmin(np.abs(curve.displacement - s))) for s in case.output.field_strains})
    return sorted({n // 2, n - 1})


def field_figure(case, run: RunData, mesh, curve: bvp.LoadCurve, path: Path) -> Path:
    """Shear strain and void ratio (and its change since record 1) on the deformed mesh at the field records."""
    x_label = bvp.AXES[curve.kind][0]
    void = run.void_ratio
    base = void[1] if void is not None and len(void) > 1 else None
    panels = []
    for k in field_records(case, curve):
        title = f"{x_label} = {curve.displacement[k]:.4f}\npressure / q0 = {curve.pressure[k]:.3f}"
        panels.append(plots.FieldPanel(title, mesh, run.u[k], run.F[k], None if void is None else void[k], base))
    return plots.field_grid(panels, case.title(), path)


def plot_run(folder: Path, case, run: RunData | None) -> list[Path]:
    """The figures of a footing or wall run folder; logs the closed-form ratios (the run's log keeps them)."""
    if run is None or run.u is None:
        return []
    folder = Path(folder)
    mesh = make_mesh(case)
    curve = bvp.load_curve(case, run, mesh)
    direct_file = folder / "direct.h5"
    found = bvp.limits(curve.kind, curve, direct_file, case.sigma0) if direct_file.is_file() else []
    for line in bvp.summary(curve, found):
        logger.info("%s", line)
    written = [load_figure(case, {"FEM x DEM": curve}, found, folder / FILES[curve.kind])]
    if run.F is not None:
        written.append(field_figure(case, run, mesh, curve, folder / "fields.png"))
    return written


def compare_runs(entries: list[tuple[str, object, RunData]], direct_file: Path | None, out: Path, at: float | None):
    """Footing or wall runs side by side (``cases compare``): ``entries`` (label, case, run) of one kind, the
    closed-form limits from ``direct_file`` (the first run's direct DEM, or None), their load curves in one
    figure and their fields at the record nearest the displacement ``at`` (default: the largest every run
    reached), into ``out``."""
    meshes = [run_mesh(case, run) for _, case, run in entries]
    curves = {label: bvp.load_curve(case, run, mesh) for (label, case, run), mesh in zip(entries, meshes, strict=True)}
    kinds = {curve.kind for curve in curves.values()}
    if len(kinds) > 1:
        raise CaseError(f"compare: runs of one kind expected, got {' and '.join(sorted(kinds))}")
    first = entries[0][1]
    found = bvp.limits(kinds.pop(), next(iter(curves.values())), direct_file, first.sigma0) if direct_file else []
    written = [load_figure(first, curves, found, out / f"compare-{FILES[first.loading.kind]}")]
    at = at if at is not None else min(float(np.nanmax(c.displacement)) for c in curves.values())
    panels = []
    for (label, _, run), mesh, curve in zip(entries, meshes, curves.values(), strict=True):
        k = int(np.argmin(np.abs(curve.displacement - at)))
        void = run.void_ratio
        title = f"{label}\n{bvp.AXES[curve.kind][0]} = {curve.displacement[k]:.4f}"
        base = void[1] if void is not None and len(void) > 1 else None
        panels.append(plots.FieldPanel(title, mesh, run.u[k], run.F[k], None if void is None else void[k], base))
    written.append(plots.field_grid(panels, f"Gauss-point fields at {bvp.AXES[first.loading.kind][0]} = {at:.4f}",
                                    out / "compare-fields.png"))  # fmt: skip
    return written
