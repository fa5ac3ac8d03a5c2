"""What accuracy costs in time: one knob at a time around the defaults, a small grid, a Pareto front.

    /usr/bin/python3 -m bench.study [--quick] [--only KNOB ...] [--out DIR] [--workers N]
    /usr/bin/python3 -m bench.study page --from DIR [--docs DIR] [--machine TEXT]

Every point of the sweep is a real run of the shipped drained biaxial case (lubricated platens: a
homogeneous test, so its own direct DEM is its exact twin) through the CLI
(``python3 -m cases run ... --set KEY=VALUE``), which also runs that direct DEM at the same settings.
Each distinct sample (REV size, seed) also gets a slow-limit direct DEM (``steps_per_strain = 1e7``).
Errors, each on the stress ratio q/p' (compression positive):

- ``coupling_error``: max relative deviation from the run's own direct DEM (same sample, same
  quasi-static settings) up to that reference's peak: what the FEM x DEM coupling itself costs;
- ``physics_error``: the same against the slow-limit direct DEM: what rate and relaxation cost;
- ``peak_error`` (relative error of the peak ratio against the slow limit), ``peak_shift`` (difference
  of its axial strain) and ``vmin_error`` (relative error of the volumetric minimum).

Outputs in ``--out`` (default runs/study): ``study.csv`` (one row per run: every knob, wall time,
REV runs, DEM steps, Newton iterations, the errors), ``study-front.png`` (error vs wall time, one
panel per knob, the Pareto front over all runs marked), ``study-cost.png`` (cost vs REV size and vs
number of Gauss points on log axes with fitted exponents), ``STUDY.md`` (the table and the front) and
``provenance.json`` (commit, date, machine). Finished runs are reused (their folders stay), so an
interrupted study continues where it stopped. ``python3 -m bench.study page --from DIR`` writes
docs/validation/study.md and its figures from DIR/study.csv.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import subprocess
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from cases.overrides import relaxation_overrides
from cases.provenance import Provenance
from cases.schema import toml_value
from yade_rev.spec import QuasiStatic

log = logging.getLogger("bench.study")

ROOT = Path(__file__).resolve().parents[1]
CASE = "biaxial-drained-lubricated"
#: The heterogeneous case of the mesh knob (``rough_mesh``: n x n Q8 elements, 100-disc REVs, to 1 %); its
#: error is measured against its finest mesh, the only reference a non-homogeneous field has.
ROUGH_CASE = "biaxial-drained-rough"
ROUGH_BASE = ("rev.n_discs=100", "loading.axial_strain=0.01", "loading.n_steps=10", "direct.n_records=10")
#: The slow limit: ten times slower loading than the default (YADE-NOTES, "Quasi-static increments").
SLOW_STEPS_PER_STRAIN = 1.0e7


@dataclasses.dataclass(frozen=True)
class Knob:
    """One setting the study varies: its case key and the values tried (the default among them)."""

    name: str
    key: str
    values: tuple
    default: object

    def overrides(self, value) -> tuple[str, ...]:
        if self.name == "mesh":
            return (f"mesh.nx={value}", f"mesh.ny={value}")
        if self.name == "relaxation":  # "none" (the shipped cases), or relaxed to this unbalanced-force ratio
            if value == "none":
                return relaxation_overrides(QuasiStatic().loading_only())
            return (*relaxation_overrides(QuasiStatic()), f"{self.key}={toml_value(value)}")
        if self.name == "tolerance":  # the floor acceptance must stay at or above the tolerance
            return (f"{self.key}={toml_value(value)}", f"solver.acceptable_residual={toml_value(max(2e-2, 2 * value))}")
        return (f"{self.key}={toml_value(value)}",)


@dataclasses.dataclass(frozen=True)
class Extent:
    """How big the study is: the base overrides every run gets and the values of every knob."""

    name: str
    base: tuple[str, ...]
    knobs: tuple[Knob, ...]
    grid: tuple[str, str]
    grid_values: dict
    gauss_points: tuple[int, ...]
    rough_meshes: tuple[int, ...] = ()


def extents() -> dict[str, Extent]:
    """The default extent (under an hour on 2 cores) and the quick one (a few minutes)."""
    full = Extent(
        name="default",
        base=("mesh.nx=1", "mesh.ny=1", "loading.axial_strain=0.012", "loading.n_steps=12", "direct.n_records=12"),
        knobs=(
            Knob("n_discs", "rev.n_discs", (100, 200, 400, 800), 400),
            Knob("steps_per_strain", "rev.quasi_static.steps_per_strain", (1e5, 3e5, 1e6, 3e6), 1e6),
            Knob("relaxation", "rev.quasi_static.relax_tolerance", ("none", 1e-2, 1e-3, 1e-4), "none"),
            Knob("n_steps", "loading.n_steps", (6, 12, 24), 12),
            Knob("delta", "tangent.delta", (1e-5, 1e-4, 1e-3), 1e-4),
            Knob(
                "tangent", "tangent.kind", ("forward", "central", "modified", "lagged", "secant", "elastic"), "secant"
            ),
            Knob("tolerance", "solver.residual_tolerance", (3e-2, 1e-2, 3e-3), 1e-2),
            Knob("selective", "selective.enabled", (False, True), False),  # resting points (coupling.selective)
        ),
        grid=("n_discs", "steps_per_strain"),
        grid_values={"n_discs": (200, 800), "steps_per_strain": (3e5, 3e6)},
        gauss_points=(4, 8, 16),
        rough_meshes=(1, 2, 3),
    )
    quick = Extent(
        name="quick",
        base=(
            "mesh.nx=1",
            "mesh.ny=1",
            "rev.n_discs=100",
            "loading.axial_strain=0.002",
            "loading.n_steps=2",
            "direct.n_records=2",
        ),
        knobs=(
            Knob("n_discs", "rev.n_discs", (50, 100), 100),
            Knob("steps_per_strain", "rev.quasi_static.steps_per_strain", (3e5, 1e6), 1e6),
        ),
        grid=("n_discs", "steps_per_strain"),
        grid_values={},
        gauss_points=(4,),
    )
    return {"default": full, "quick": quick}


# ----------------------------------------------------------------------------------------------
# Runs
# ----------------------------------------------------------------------------------------------
def _slug(overrides: Iterable[str]) -> str:
    text = "_".join(o.replace("rev.quasi_static.", "qs.").replace("=", "-") for o in overrides) or "defaults"
    return "".join(c if c.isalnum() or c in "-_." else "" for c in text)


def _cli(args: list[str], log_path: Path) -> None:
    """Run ``python3 -m cases ARGS``; its output goes to ``log_path``; a failed run raises."""
    with open(log_path, "w") as handle:
        code = subprocess.call([sys.executable, "-m", "cases", *args], cwd=ROOT, stdout=handle, stderr=handle)
    if code not in (0, 1):  # 1: a run that stopped (its converged steps stand and are measured)
        raise RuntimeError(f"`python3 -m cases {' '.join(args)}` exited {code}; see {log_path}")


def run_point(out: Path, overrides: tuple[str, ...], workers: int, case: str = CASE) -> Path:
    """The FEM x DEM run (and its own direct DEM) of one point; reused when its folder is complete."""
    folder = out / "runs" / (_slug(overrides) if case == CASE else f"{case}_{_slug(overrides)}")
    if not (folder / "run.h5").is_file():
        sets = [a for o in overrides for a in ("--set", o)]
        folder.parent.mkdir(parents=True, exist_ok=True)
        _cli(
            ["run", case, "--out", str(folder), "--workers", str(workers), *sets], folder.parent / f"{folder.name}.log"
        )
    return folder


def slow_limit(out: Path, overrides: tuple[str, ...]) -> Path:
    """The slow-limit direct DEM of the sample the overrides name (REV size and seed; loading kept)."""
    sample = tuple(o for o in overrides if o.startswith(("rev.n_discs", "rev.seed", "loading.", "direct.", "mesh.")))
    sample = tuple(o for o in sample if not o.startswith("loading.n_steps"))
    slow = (*sample, f"rev.quasi_static.steps_per_strain={SLOW_STEPS_PER_STRAIN!r}")
    folder = out / "slow" / _slug(slow)
    if not (folder / "direct.h5").is_file():
        sets = [a for o in slow for a in ("--set", o)]
        folder.parent.mkdir(parents=True, exist_ok=True)
        _cli(["run", CASE, "--direct-dem", "--out", str(folder), *sets], folder.parent / f"{folder.name}.log")
    return folder


# ----------------------------------------------------------------------------------------------
# Measures
# ----------------------------------------------------------------------------------------------
def ratio_error(curve, reference) -> dict:
    """Errors of ``curve``'s stress ratio against ``reference`` (both cases.results.Curve).

    The curves are compared at the axial strains both have a record at (the reference's ratio
    interpolated only where fewer than three records are common: a straight line between records
    misses the response's curvature, 25 % at eps_a = 5e-4 between the records at 0 and 1e-3, measured);
    ``max`` is the largest relative deviation up to the reference's peak; ``peak``: relative error of the peak ratio;
    ``peak_shift``: difference of the axial strains of the peaks; ``vmin``: relative error of the
    minimum of eps_v.
    """
    ref_ratio = np.interp(curve.eps_a, reference.eps_a, reference.ratio)
    common = np.isclose(curve.eps_a[:, None], reference.eps_a[None, :], rtol=0, atol=1e-9).any(axis=1)
    peak_ref, eps_peak_ref = reference.peak()
    up_to = (curve.eps_a > 0) & (curve.eps_a <= eps_peak_ref + 1e-12)
    if np.count_nonzero(common & up_to) >= 3:
        up_to &= common
    rel = np.abs(curve.ratio - ref_ratio) / np.abs(ref_ratio)
    peak, eps_peak = curve.peak()
    vmin, _ = curve.volumetric_minimum()
    vmin_ref, _ = reference.volumetric_minimum()
    return {
        "max": float(np.max(rel[up_to])) if up_to.any() else float("nan"),
        "peak": abs(peak - peak_ref) / peak_ref,
        "peak_shift": eps_peak - eps_peak_ref,
        "vmin": abs(vmin - vmin_ref) / abs(vmin_ref) if vmin_ref else float("nan"),
    }


def measure(folder: Path, slow: Path | None) -> dict:
    """One CSV row's measured part: cost (wall time, REV runs, DEM steps, Newton) and errors (none without
    a slow-limit reference ``slow``: the rough case's, set by ``against_finest_mesh``)."""
    from cases.figures import curves_of, read_folder_run, run_case_of
    from cases.results import direct_curve

    case = run_case_of(folder)
    run = read_folder_run(folder)
    curves = curves_of(folder, case, run=run)
    fem, own = curves["fem"], curves["direct"]
    nothing = dict.fromkeys(("max", "peak", "peak_shift", "vmin"), float("nan"))
    coupling, physics = nothing, nothing
    if slow is not None:
        reference = direct_curve(slow / "direct.h5", case.sigma0, "slow limit")
        coupling, physics = ratio_error(fem, own), ratio_error(fem, reference)

    def total(name: str) -> float:
        return float(np.sum(run.column(name)))

    return {
        "status": run.status,
        "eps_reached": float(fem.eps_a[-1]),
        "wall_time": total("wall_time"),
        "direct_wall_time": float(own.extra.get("wall_time", np.nan)),
        "rev_runs": int(total("rev_runs")),
        "shared_runs": int(total("saved_runs")),
        "dem_steps": int(total("dem_steps")),
        "newton_iterations": int(total("iterations")),
        "steps": run.n_records - 1,
        "cuts": int(total("cuts")),
        "coupling_error": coupling["max"],
        "physics_error": physics["max"],
        "peak_error": physics["peak"],
        "peak_shift": physics["peak_shift"],
        "vmin_error": physics["vmin"],
        "folder": str(folder),
    }


def against_finest_mesh(rows: list[dict]) -> None:
    """The rough_mesh rows' ``mesh_error``: ratio_error's max against the finest mesh's curve (in place)."""
    from cases.figures import curves_of, run_case_of

    mine = [r for r in rows if r["knob"] == "rough_mesh"]
    if len(mine) < 2:
        return
    curve = {r["value"]: curves_of(Path(r["folder"]), run_case_of(Path(r["folder"])))["fem"] for r in mine}
    finest = max(curve)
    for row in mine:
        row["mesh_error"] = ratio_error(curve[row["value"]], curve[finest])["max"] if row["value"] != finest else 0.0


def pareto(points: np.ndarray) -> np.ndarray:
    """Indices of the points (n, 2) = (cost, error) that no other point beats in both (lower is better)."""
    order = np.lexsort((points[:, 1], points[:, 0]))
    front, best = [], np.inf
    for i in order:
        if np.isfinite(points[i, 1]) and points[i, 1] < best:
            front.append(int(i))
            best = points[i, 1]
    return np.array(front, dtype=int)


def fit_exponent(x: np.ndarray, y: np.ndarray) -> float:
    """Slope of log y against log x (least squares): cost ~ x^exponent."""
    ok = (x > 0) & (y > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


# ----------------------------------------------------------------------------------------------
# The sweep
# ----------------------------------------------------------------------------------------------
def merged(*groups: Iterable[str]) -> tuple[str, ...]:
    """Overrides with the last value of each key kept (so the default point of every knob is one run)."""
    table: dict[str, str] = {}
    for group in groups:
        for override in group:
            key, _, value = override.partition("=")
            table[key] = value
    return tuple(f"{key}={value}" for key, value in table.items())


def plan(extent: Extent, only: tuple[str, ...]) -> list[dict]:
    """Every point of the sweep: the knob it belongs to, its value, its overrides."""
    points: list[dict] = []
    names = {k.name for k in extent.knobs}
    unknown = set(only) - names - {"grid", "gauss_points", "rough_mesh"}
    if unknown:
        raise ValueError(
            f"unknown knob(s) {sorted(unknown)}: expected some of {sorted(names)}, grid, gauss_points, rough_mesh"
        )
    for knob in extent.knobs:
        if only and knob.name not in only:
            continue
        for value in knob.values:
            points.append({"knob": knob.name, "value": value, "overrides": merged(extent.base, knob.overrides(value))})
    if extent.grid_values and (not only or "grid" in only):
        first, second = extent.grid
        by_name = {k.name: k for k in extent.knobs}
        for a in extent.grid_values[first]:
            for b in extent.grid_values[second]:
                points.append(
                    {
                        "knob": "grid",
                        "value": f"{a}/{b}",
                        "overrides": merged(extent.base, by_name[first].overrides(a), by_name[second].overrides(b)),
                    }
                )
    if not only or "gauss_points" in only:
        for n_gp in extent.gauss_points:
            nx = {4: 1, 8: 2, 16: 2}.get(n_gp, 1)
            ny = {4: 1, 8: 1, 16: 2}.get(n_gp, 1)
            # Cost only: every Gauss point its own sample (seed), two small steps.
            mesh = (f"mesh.nx={nx}", f"mesh.ny={ny}", "pool.heterogeneous_seeds=true")
            steps = ("loading.axial_strain=0.002", "loading.n_steps=2", "direct.n_records=2")
            points.append({"knob": "gauss_points", "value": n_gp, "overrides": merged(extent.base, steps, mesh)})
    if not only or "rough_mesh" in only:
        for n in extent.rough_meshes:
            overrides = merged(ROUGH_BASE, (f"mesh.nx={n}", f"mesh.ny={n}"))
            points.append({"knob": "rough_mesh", "value": n, "overrides": overrides, "case": ROUGH_CASE})
    return points


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["page"]:  # docs/validation/study.md from a study's folder
        from bench.study_figures import page_main

        return page_main(argv[1:], pareto, fit_exponent)
    parser = argparse.ArgumentParser(prog="python3 -m bench.study", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few minutes: 100 discs, two steps, two knobs")
    parser.add_argument(
        "--only", nargs="+", default=(), metavar="KNOB", help="only these knobs (grid, gauss_points too)"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "study")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    extent = extents()["quick" if args.quick else "default"]
    try:
        points = plan(extent, tuple(args.only))
    except ValueError as error:
        print(f"study: error: {error}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    started = time.perf_counter()
    for i, point in enumerate(points, 1):
        t0 = time.perf_counter()
        folder = run_point(args.out, point["overrides"], args.workers, point.get("case", CASE))
        slow = None if "case" in point else slow_limit(args.out, point["overrides"])
        row = {"knob": point["knob"], "value": point["value"], **knob_values(extent, point), **measure(folder, slow)}
        if point["knob"] in ("gauss_points", "rough_mesh"):
            # Gauss points with their own seeds have no single-sample direct DEM: a cost measurement only.
            for name in ("coupling_error", "physics_error", "peak_error", "peak_shift", "vmin_error"):
                row[name] = float("nan")
        rows.append(row)
        elapsed = time.perf_counter() - started
        log.info(
            "%d/%d %s = %s: wall %.1f s, coupling error %.2g, physics error %.2g (%.0f s here, %.0f s in all)",
            i, len(points), point["knob"], point["value"], row["wall_time"], row["coupling_error"],
            row["physics_error"], time.perf_counter() - t0, elapsed,
        )  # fmt: skip
    against_finest_mesh(rows)
    from bench.study_figures import write_csv, write_outputs

    written = [write_csv(args.out / "study.csv", rows), Provenance.now().write(args.out)]
    written += write_outputs(args.out, rows, pareto, fit_exponent, extent.name)
    print(f"study: {len(rows)} runs in {time.perf_counter() - started:.0f} s")
    for path in written:
        print(f"study: wrote {path}")
    return 0


def knob_values(extent: Extent, point: dict) -> dict:
    """Every knob's value in this run (the default unless this run or its grid point sets it)."""
    values = {k.name: k.default for k in extent.knobs}
    for override in point["overrides"]:
        key, _, raw = override.partition("=")
        for knob in extent.knobs:
            if knob.key == key:
                values[knob.name] = raw.strip('"')
    return values


if __name__ == "__main__":
    sys.exit(main())
