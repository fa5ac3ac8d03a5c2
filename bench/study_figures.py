"""The outputs of ``bench.study``: its CSV, figures (error vs wall time, cost vs size) and markdown table,
in its own folder (STUDY.md) or as docs/validation/study.md (``python3 -m bench.study page --from DIR``,
from DIR/study.csv alone: a rerun of the page replaces its table and redraws its figures)."""

from __future__ import annotations

import argparse
import csv
import shutil
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from cases.provenance import Provenance, header
from cases.validation import DOCS, shown, write_page

TEXT_COLUMNS = ("knob", "value", "relaxation", "tangent", "status", "folder")
FIGURES = ("study-front.png", "study-cost.png")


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


def write_markdown(
    path: Path, rows: list[dict], pareto, fit_exponent, title: str, made: str, figures: str = ""
) -> Path:
    """STUDY.md or the study's page: every run, the Pareto front and the cost exponents, from the study's
    numbers; ``made`` the header line, ``figures`` the figures' folder relative to the page."""
    wall = _array(rows, "wall_time")
    error = np.fmax(_array(rows, "physics_error"), _array(rows, "coupling_error"))
    front = pareto(np.column_stack([wall, error]))
    lines = [
        f"# {title}",
        "",
        made,
        "",
        "One knob at a time around the defaults on a 1x1 Q8 lubricated biaxial test, a grid of REV size x loading",
        "rate, cost against the number of Gauss points, and the rough platen on n x n meshes. Errors are max",
        "relative deviations of q/p' up to the reference's peak: against the run's own direct DEM (coupling) and",
        "against a slow-limit direct DEM of the same sample (physics: what rate and relaxation cost).",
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
    lines += ["", f"![error vs wall time]({figures}study-front.png)", "", f"![cost vs size]({figures}study-cost.png)"]
    return write_page(path, lines)


def write_csv(path: Path, rows: list[dict]) -> Path:
    """study.csv: one row per run, every column any row has."""
    names: list[str] = []
    for row in rows:
        names.extend(k for k in row if k not in names)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
    return path


def _number(text: str):
    if text == "":
        return float("nan")
    try:
        return int(text)
    except ValueError:
        return float(text)


def read_csv(path: Path) -> list[dict]:
    """The rows of a study.csv, numbers as numbers (the knob's value as written)."""
    with open(path, newline="") as handle:
        return [{k: v if k in TEXT_COLUMNS else _number(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def write_outputs(out: Path, rows: list[dict], pareto, fit_exponent, extent: str) -> list[Path]:
    """The study's figures and STUDY.md in its own folder ``out``."""
    made = header(f"python3 -m bench.study --out {shown(out)}", (shown(out), Provenance.read(out, [])))
    return [
        front_figure(out / FIGURES[0], rows, pareto),
        cost_figure(out / FIGURES[1], rows, fit_exponent),
        write_markdown(out / "STUDY.md", rows, pareto, fit_exponent, f"Accuracy versus cost ({extent} extent)", made),
    ]


def page(source: Path, pareto, fit_exponent, docs: Path = DOCS, machine: str | None = None) -> Path:
    """docs/validation/study.md and study/ (the CSV, both figures redrawn) from SOURCE/study.csv."""
    table = Path(source) / "study.csv"
    if not table.is_file():
        raise FileNotFoundError(f"{source}: no study.csv; expected the --out folder of `python3 -m bench.study`")
    rows = read_csv(table)
    made = Provenance.read(source, [table], machine)
    folder = docs / "study"
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / table.name).exists() or not (folder / table.name).samefile(table):
        shutil.copyfile(table, folder / table.name)
    made.write(folder)
    front_figure(folder / FIGURES[0], rows, pareto)
    cost_figure(folder / FIGURES[1], rows, fit_exponent)
    line = header(f"python3 -m bench.study page --from {shown(source)}", (shown(source), made))
    return write_markdown(docs / "study.md", rows, pareto, fit_exponent, "What accuracy costs in time", line, "study/")


def page_main(argv: list[str], pareto, fit_exponent) -> int:
    """``python3 -m bench.study page --from DIR [--docs DIR] [--machine TEXT]``."""
    parser = argparse.ArgumentParser(prog="python3 -m bench.study page", description="docs/validation/study.md")
    parser.add_argument("--from", dest="source", type=Path, required=True, help="a study's --out folder")
    parser.add_argument("--docs", type=Path, default=DOCS)
    parser.add_argument("--machine", help="the machine of results stored without a provenance.json")
    args = parser.parse_args(argv)
    try:
        path = page(args.source, pareto, fit_exponent, args.docs, args.machine)
    except FileNotFoundError as error:
        print(f"study: error: {error}", file=sys.stderr)
        return 2
    print(f"study: wrote {shown(path)}")
    return 0
