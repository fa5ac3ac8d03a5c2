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

if TYPE_CHECKING:
    from coupling.runfile import RunData

logger = logging.getLogger(__name__)
#: The figure files, by kind.
FILES = {"footing": "load-settlement.png", "wall": "wall-pressure.png"}
LINE_STYLES = {"peak": "--", "critical state": ":"}


def load_figure(case, curve: bvp.LoadCurve, found: list[bvp.Limit], path: Path) -> Path:
    """Mean pressure / q0 against displacement / reference length, the closed-form limits as horizontal lines
    and the ratios of the measured peak to them printed under the axes."""
    x_label, y_label, name = bvp.AXES[curve.kind]
    fig, ax = plt.subplots(figsize=plots.SIZE_ONE, layout="constrained")
    ax.plot(curve.displacement, curve.pressure, color="tab:red", marker=".", ms=4, label="FEM x DEM")
    for limit in found:
        ax.axhline(
            limit.value, color="black", ls=LINE_STYLES.get(limit.label, "-."), lw=1,
            label=f"{name}, {limit.label} phi = {np.degrees(limit.phi):.1f} deg",
        )  # fmt: skip
    ax.set(xlabel=f"{x_label} (-)", ylabel=f"{y_label} (-)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, loc="lower right")
    peak, _ = curve.peak()
    text = "\n".join(f"peak / ({limit.label} {name}) = {limit.ratio:.3f}" for limit in found)
    ax.set_title(f"peak {peak:.3f} q0" + (f"\n{text}" if text else ""), fontsize=8)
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
    written = [load_figure(case, curve, found, folder / FILES[curve.kind])]
    if run.F is not None:
        written.append(field_figure(case, run, mesh, curve, folder / "fields.png"))
    return written
