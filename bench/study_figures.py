"""Figures and the markdown summary of ``bench.study`` (error vs wall time, cost vs size)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _array(rows: list[dict], name: str) -> np.ndarray:
    return np.array([float(r.get(name, np.nan)) for r in rows], dtype=float)


def front_figure(path: Path, rows: list[dict], pareto) -> Path:
    """Error (coupling and physics) vs wall time, one panel per knob, the Pareto front over all runs."""
    knobs = list(dict.fromkeys(r["knob"] for r in rows if r["knob"] != "gauss_points"))
    wall = _array(rows, "wall_time")
    error = np.fmax(_array(rows, "physics_error"), _array(rows, "coupling_error"))
    front = set(pareto(np.column_stack([wall, error])).tolist())
    n = max(len(knobs), 1)
    cols = min(n, 3)
    fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(4.2 * cols, 3.4 * ((n + cols - 1) // cols)))
    axes = np.atleast_1d(axes).ravel()
    for ax, knob in zip(axes, knobs, strict=False):
        ax.scatter(wall, 100 * error, s=10, color="0.8", label="all runs")
        mine = [i for i, r in enumerate(rows) if r["knob"] == knob]
        ax.plot(wall[mine], 100 * _array([rows[i] for i in mine], "physics_error"), "o-", label="vs slow limit")
        ax.plot(wall[mine], 100 * _array([rows[i] for i in mine], "coupling_error"), "s--", label="vs own direct DEM")
        if knob == "rough_mesh":  # a heterogeneous field: against its finest mesh
            ax.plot(wall[mine], 100 * _array([rows[i] for i in mine], "mesh_error"), "^-", label="vs finest mesh")
        for i in mine:
            ax.annotate(str(rows[i]["value"]), (wall[i], 100 * error[i]), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")  # fmt: skip
        on_front = sorted(front, key=lambda i: wall[i])
        ax.plot(wall[on_front], 100 * error[on_front], "k:", lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("max error of q/p' to the peak (%)")
        ax.set_title(knob, fontsize=10)
    for ax in axes[len(knobs) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def cost_figure(path: Path, rows: list[dict], fit_exponent) -> Path:
    """Wall time per load step vs REV size and vs number of Gauss points (log axes, fitted exponents)."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    panels = (
        (axes[0], "n_discs", "discs per REV"),
        (axes[1], "gauss_points", "Gauss points (own seeds, 2 steps)"),
        (axes[2], "rough_mesh", "Gauss points (rough platen, n x n Q8)"),
    )
    for ax, knob, label in panels:
        mine = [r for r in rows if r["knob"] == knob]
        if mine:
            x = np.array([_points(r) for r in mine])
            y = _array(mine, "wall_time") / np.maximum(_array(mine, "steps"), 1)
            exponent = fit_exponent(x, y)
            ax.loglog(x, y, "o-", label=f"wall time per step ~ N^{exponent:.2f}")
            ax.legend(fontsize=8)
        ax.set_xlabel(label)
        ax.set_ylabel("wall time per load step (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _points(row: dict) -> float:
    """The size a cost row varies: discs, Gauss points, or the rough mesh's Gauss points (4 n^2)."""
    return 4.0 * float(row["value"]) ** 2 if row["knob"] == "rough_mesh" else float(row["value"])


def write_markdown(path: Path, rows: list[dict], pareto, fit_exponent, extent: str) -> Path:
    """STUDY.md: every run, the Pareto front and the cost exponents, from the study's own numbers."""
    wall = _array(rows, "wall_time")
    error = np.fmax(_array(rows, "physics_error"), _array(rows, "coupling_error"))
    front = pareto(np.column_stack([wall, error]))
    lines = [
        f"# Accuracy versus cost ({extent} extent)",
        "",
        "Made by `python3 -m bench.study" + (" --quick" if extent == "quick" else "") + "`. Errors are max relative",
        "deviations of q/p' up to the reference's peak: against the run's own direct DEM (coupling) and against",
        "a slow-limit direct DEM of the same sample (physics: what rate and relaxation cost).",
        "",
        "| knob | value | status | wall (s) | direct (s) | ratio | REV runs | DEM steps | Newton | coupling err | "
        "physics err | peak err | front |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for i, r in enumerate(rows):
        ratio = r["wall_time"] / r["direct_wall_time"] if r["direct_wall_time"] else float("nan")
        lines.append(
            f"| {r['knob']} | {r['value']} | {r['status']} | {r['wall_time']:.1f} | {r['direct_wall_time']:.1f} | "
            f"{ratio:.1f} | {r['rev_runs']} | {r['dem_steps']} | {r['newton_iterations']} | "
            f"{100 * r['coupling_error']:.2f} % | {100 * r['physics_error']:.2f} % | {100 * r['peak_error']:.2f} % | "
            f"{'yes' if i in set(front.tolist()) else ''} |"
        )
    rough = [r for r in rows if r["knob"] == "rough_mesh"]
    if rough:
        lines += [
            "",
            "Rough platen (heterogeneous), 100-disc REVs to 1 %, n x n Q8; error against the finest mesh:",
            "",
        ]
        lines += [
            f"- {r['value']} x {r['value']} ({_points(r):.0f} Gauss points): {r['status']}, {r['wall_time']:.1f} s, "
            f"{r['rev_runs']} REV runs, {100 * r.get('mesh_error', float('nan')):.2f} %"
            for r in rough
        ]
    labels = (
        ("n_discs", "REV size"),
        ("gauss_points", "number of Gauss points"),
        ("rough_mesh", "rough mesh's Gauss points"),
    )
    for knob, label in labels:
        mine = [r for r in rows if r["knob"] == knob]
        if len(mine) >= 2:
            x = np.array([_points(r) for r in mine])
            y = _array(mine, "wall_time") / np.maximum(_array(mine, "steps"), 1)
            lines += ["", f"Wall time per load step grows as ({label})^{fit_exponent(x, y):.2f}."]
    lines += ["", "![error vs wall time](study-front.png)", "", "![cost vs size](study-cost.png)", ""]
    path.write_text("\n".join(lines))
    return path
