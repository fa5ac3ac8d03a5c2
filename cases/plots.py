"""The paper's figures (matplotlib, Agg): curves in soil-mechanics convention, normalised by sigma0.

Fig. 2 oedometer: sigma_yy / sigma0 and K0 = sigma_xx / sigma_yy vs vertical strain.
Fig. 3 drained biaxial: q / p' and eps_v vs eps_a (lubricated, rough, direct DEM).
Fig. 4 undrained biaxial: q / sigma0 vs p' / sigma0.
Gauss-point maps (rough platen): shear strain and void ratio on the deformed mesh.
"""

from __future__ import annotations

import logging
import textwrap
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.ticker import MaxNLocator

from cases.mechanics import shear_strain
from cases.results import Curve

logger = logging.getLogger(__name__)
DPI = 150
# Paper-like sizes: a two-panel figure one text width across, a one-panel figure a column wide.
SIZE_TWO = (10.0, 4.2)
SIZE_ONE = (5.6, 4.6)
STYLES = {  # by label prefix, the first that matches
    "direct DEM, relaxed": {"color": "0.45", "ls": ":", "marker": "s", "ms": 2.5, "mfc": "none"},
    "direct DEM": {"color": "black", "ls": "--", "marker": "o", "ms": 3, "mfc": "none"},
}


def _style(curve: Curve, index: int) -> dict:
    for key, style in STYLES.items():
        if curve.label.startswith(key):
            return dict(style)
    colors = ["tab:red", "tab:blue", "tab:green", "tab:purple"]
    return {"color": colors[index % len(colors)], "ls": "-", "marker": ".", "ms": 4}


def _ticks(*axes) -> None:
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(6))


TITLE_POINTS = 9


def _title(fig, text: str) -> None:
    # Wrapped to the figure's width: a character is about 0.55 em wide, 72 points an inch.
    width = max(40, int(fig.get_figwidth() * 72 / (0.55 * TITLE_POINTS)) - 4)
    fig.suptitle("\n".join(textwrap.wrap(text, width)), fontsize=TITLE_POINTS)


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    logger.info("wrote %s", path)
    return path


def _mark_steps(ax, curve: Curve, x: np.ndarray, y: np.ndarray, style: dict) -> None:
    """Hollow circles on the records of steps accepted at their best iterate after a stall, crosses on
    those of stabilised steps (fem.NewtonSettings.stabilisation), in the curve's colour (their labels
    leave the curve's name out: with it the legend was wider than the axes and hid the y label)."""
    kept = curve.kept[: len(x)]
    if kept.any():
        ax.plot(
            x[kept], y[kept], ls="none", marker="o", ms=7, mfc="none", color=style.get("color", "k"),
            label=f"best iterate kept ({int(kept.sum())})",
        )  # fmt: skip
    force = curve.stabilising[: len(x)]
    stabilised = force > 0
    if stabilised.any():
        ax.plot(
            x[stabilised], y[stabilised], ls="none", marker="x", ms=7, color=style.get("color", "k"),
            label=f"stabilised ({int(stabilised.sum())}, force up to {force.max():.2g})",
        )  # fmt: skip


def _finish(fig, axes, title: str, path: Path) -> Path:
    """Grid and legend on every axis, the figure's title, and save it."""
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    _title(fig, title)
    return _save(fig, path)


def fig2_oedometer(curves: list[Curve], title: str, path: Path) -> Path:
    fig, (a, b) = plt.subplots(1, 2, figsize=SIZE_TWO, layout="constrained")
    for i, c in enumerate(curves):
        st = _style(c, i)
        a.plot(c.eps_a, c.syy / c.sigma0, label=c.label, **st)
        b.plot(c.eps_a[1:], c.k0[1:], label=c.label, **st)
        _mark_steps(a, c, c.eps_a, c.syy / c.sigma0, st)
    a.set(
        xlabel=r"vertical strain $\varepsilon_{yy}$ (-)",
        ylabel=r"$\sigma_{yy}/\sigma_0$ (-)",
        title="vertical stress",
    )
    b.set(
        xlabel=r"vertical strain $\varepsilon_{yy}$ (-)",
        ylabel=r"$K_0=\sigma_{xx}/\sigma_{yy}$ (-)",
        title=r"$K_0$ (paper: 0.4-0.5)",
    )
    b.axhspan(0.4, 0.5, color="0.9", zorder=0)
    _ticks(a, b)
    return _finish(fig, (a, b), "Fig. 2 oedometer: " + title, path)


def fig3_drained(curves: list[Curve], title: str, path: Path) -> Path:
    fig, (a, b) = plt.subplots(1, 2, figsize=SIZE_TWO, layout="constrained")
    for i, c in enumerate(curves):
        st = _style(c, i)
        a.plot(c.eps_a, c.ratio, label=c.label, **st)
        b.plot(c.eps_a, c.eps_v, label=c.label, **st)
        _mark_steps(a, c, c.eps_a, c.ratio, st)
    a.set(
        xlabel=r"axial strain $\varepsilon_a$ (-)",
        ylabel=r"deviatoric stress ratio $q/p'$ (-)",
        title="stress ratio",
    )
    b.set(
        xlabel=r"axial strain $\varepsilon_a$ (-)",
        ylabel=r"volumetric strain $\varepsilon_v$ (-), dilation > 0",
        title="volumetric strain",
    )
    b.axhline(0.0, color="0.6", lw=0.8)
    _ticks(a, b)
    return _finish(fig, (a, b), "Fig. 3 drained biaxial: " + title, path)


def fig4_undrained(curves: list[Curve], title: str, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=SIZE_ONE, layout="constrained")
    for i, c in enumerate(curves):
        ax.plot(c.p / c.sigma0, c.q / c.sigma0, label=c.label, **_style(c, i))
        _mark_steps(ax, c, c.p / c.sigma0, c.q / c.sigma0, _style(c, i))
    ax.set(
        xlabel=r"mean effective stress $p'/\sigma_0$ (-)",
        ylabel=r"deviatoric stress $q/\sigma_0$ (-)",
        title="stress path",
    )
    return _finish(fig, (ax,), "Fig. 4 undrained biaxial: " + title, path)


def area_check(curves: list[Curve], title: str, path: Path) -> Path:
    """Undrained: (A - A0) / A0 vs axial strain (must stay at round-off)."""
    fig, ax = plt.subplots(figsize=SIZE_ONE, layout="constrained")
    for i, c in enumerate(curves):
        ax.plot(c.eps_a, c.eps_v, label=c.label, **_style(c, i))
    ax.set(xlabel=r"axial strain $\varepsilon_a$ (-)", ylabel=r"$(A-A_0)/A_0$ (-)", title="area kept constant")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    return _finish(fig, (ax,), title, path)


# ----------------------------------------------------------------------------------------------
# Gauss-point maps
# ----------------------------------------------------------------------------------------------
def gauss_cells(mesh, u: np.ndarray) -> np.ndarray:
    """One quadrilateral per Gauss point on the deformed mesh (n_gp, 4, 2), in the Gauss-point numbering: a
    quadrilateral element cut into gauss_order x gauss_order sub-cells in reference coordinates; a triangle
    whole (one point) or cut through its centroid and mid-sides into one cell per corner (three points)."""
    from fem.elements import TRIANGLES, shape_functions

    if mesh.element_type in TRIANGLES:
        cells_ref = _triangle_cells(mesh.n_gauss_per_element)
    else:
        cells_ref = _quadrilateral_cells(mesh.gauss_order)
    n_cells = len(cells_ref)
    N, _ = shape_functions(mesh.element_type, np.asarray(cells_ref).reshape(-1, 2))
    x = (mesh.nodes + u)[mesh.elements]  # (e, a, 2)
    cells = np.einsum("pa,eai->epi", N, x).reshape(mesh.n_elements, n_cells, 4, 2)
    return cells.reshape(-1, 4, 2)


def _quadrilateral_cells(order: int) -> list:
    """Reference sub-cells (4 corners each) of the Gauss points of an order x order rule, in its numbering."""
    from fem.elements import gauss_rule_quad

    gp, _ = gauss_rule_quad(order)
    edges = np.linspace(-1.0, 1.0, order + 1)
    cells_ref = []
    for xi, eta in gp:
        i = min(int(np.searchsorted(edges, xi)) - 1, order - 1)
        j = min(int(np.searchsorted(edges, eta)) - 1, order - 1)
        cells_ref.append(
            [(edges[i], edges[j]), (edges[i + 1], edges[j]), (edges[i + 1], edges[j + 1]), (edges[i], edges[j + 1])]
        )
    return cells_ref


def _triangle_cells(n_points: int) -> list:
    """Reference sub-cells of a triangle's Gauss points: the triangle itself (one point, a repeated corner) or,
    for the three-point rule (points near corners 0, 1, 2), corner, next mid-side, centroid, previous mid-side."""
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    if n_points == 1:
        return [[*corners, corners[2]]]
    if n_points != 3:
        raise ValueError(f"field maps draw triangles with 1 or 3 Gauss points, got {n_points}")
    centre = corners.mean(axis=0)
    return [
        [corners[a], 0.5 * (corners[a] + corners[(a + 1) % 3]), centre, 0.5 * (corners[a] + corners[a - 1])]
        for a in range(3)
    ]


def field_maps(
    mesh,
    u: np.ndarray,
    F: np.ndarray,
    void_ratio: np.ndarray | None,
    steps: list[int],
    eps_a: np.ndarray,
    title: str,
    path: Path,
) -> Path:
    """Shear strain (and void ratio when recorded) at the chosen steps, one column per step."""
    steps = [s for s in steps if 0 <= s < len(u)] or [len(u) - 1]
    base = void_ratio[1] if void_ratio is not None and len(void_ratio) > 1 else None
    panels = []
    for s in steps:
        void = None if void_ratio is None else void_ratio[s]
        panels.append(FieldPanel(f"step {s}, $\\varepsilon_a$ = {eps_a[s]:.4f}", mesh, u[s], F[s], void, base))
    return field_grid(panels, "Gauss-point fields: " + title, path)


@dataclass(frozen=True)
class FieldPanel:
    """One column of a field grid: a mesh at displacement u (n_nodes, 2) with its Gauss points' F
    (n_gp, 2, 2), void ratio (n_gp,) or None, and the void ratio after the first step (n_gp,) or None (the
    change since then shows a band where each point's own sample scatters the void ratio itself)."""

    title: str
    mesh: object
    u: np.ndarray
    F: np.ndarray
    void_ratio: np.ndarray | None
    void_base: np.ndarray | None = None


#: Colour maps of signed changes, centred on 0.
DIVERGING = ("coolwarm",)


def colour_limits(values: list[np.ndarray], cmap: str) -> tuple[float, float]:
    """One colour scale over the panels' values: their range, or for a diverging map a range centred on 0
    (white is no change, and a change of either sign gets a colour of the same strength)."""
    lo = min(float(np.nanmin(v)) for v in values)
    hi = max(float(np.nanmax(v)) for v in values)
    if cmap in DIVERGING:
        hi = max(abs(lo), abs(hi))
        lo = -hi
    return lo, hi


def field_grid(panels: list[FieldPanel], title: str, path: Path) -> Path:
    """Shear strain (and void ratio when every panel has one) per panel, one column each; one colour scale
    per row across the panels (so that two meshes or two steps compare at a glance)."""
    rows = [("shear strain $\\gamma$ (-)", [shear_strain(p.F) for p in panels], "viridis")]
    if all(p.void_ratio is not None for p in panels):
        rows.append(("void ratio $e$ (-)", [p.void_ratio for p in panels], "cividis"))
        if all(p.void_base is not None for p in panels):
            rows.append(("change of $e$ since step 1 (-)", [p.void_ratio - p.void_base for p in panels], "coolwarm"))
    fig, axes = plt.subplots(
        len(rows), len(panels), figsize=(3.2 * len(panels) + 1.0, 3.0 * len(rows) + 0.6),
        layout="constrained", squeeze=False,
    )  # fmt: skip
    for r, (label, values, cmap) in enumerate(rows):
        lo, hi = colour_limits(values, cmap)
        for k, panel in enumerate(panels):
            ax = axes[r, k]
            cells = gauss_cells(panel.mesh, panel.u)
            coll = PolyCollection(cells, array=values[k], cmap=cmap, edgecolors="0.3", linewidths=0.3)
            coll.set_clim(lo, hi if hi > lo else lo + 1e-12)
            ax.add_collection(coll)
            ax.autoscale_view()
            ax.set_aspect("equal")
            ax.set(title=panel.title, xlabel="x (m)", ylabel="y (m)")
        fig.colorbar(coll, ax=axes[r, :].tolist(), label=label, shrink=0.9)
    _title(fig, title)
    return _save(fig, path)
