"""Selective two-scale: which Gauss points could rest, and what resting them buys (coupling.selective).

``measure`` runs a case with every REV active and records, per Gauss point and converged step, the increment
|dF| (largest entry), the error of the linear forecast P_c + A : dF (A the point's last tangent of the step
before) against the REV's committed P, the point's stress ratio q/p against the largest it reached, and whether
it was loading or unloading; it prints how the forecast error splits over those indicators (and a CSV).

``compare`` runs the same case with ``[selective]`` off and on and prints REV runs, DEM steps, wall time, the
largest relative deviation of the platen force over the load factor, and of the Gauss-point stresses at the
last common load factor.

    PYTHONPATH=. /usr/bin/python3 bench/bench_selective.py measure biaxial-drained-rough --preset quick
    PYTHONPATH=. /usr/bin/python3 bench/bench_selective.py compare biaxial-drained-rough --preset quick \\
        --set mesh.nx=4 --set mesh.ny=4 --set loading.axial_strain=0.01
"""

from __future__ import annotations

import argparse
import csv
import logging
import tempfile
from pathlib import Path

import numpy as np

from cases import build
from cases.config import apply_overrides, case_table, load_case, parse_override, validate
from cases.runner import make_material, run_case
from coupling.run import run_two_scale
from coupling.runfile import read_run
from coupling.selective import apply, relative_error, stress_ratio

TOLERANCES = (0.005, 0.01, 0.02, 0.05)


class Recording:
    """A DemMaterial seen through fem's Material protocol, keeping each point's last tangent of a step and
    each committed F and P (every other member is the material's)."""

    def __init__(self, material):
        self._material = material
        self.steps: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (F, P, last tangent) per commit
        self._trial: tuple[np.ndarray, np.ndarray] | None = None
        self._tangent: np.ndarray | None = None

    def __getattr__(self, name):
        return getattr(self._material, name)

    def evaluate(self, F, tangent=True):
        P, A = self._material.evaluate(F, tangent)
        self._trial = (np.array(F), np.array(P))
        if A is not None:
            self._tangent = np.array(A)
        return P, A

    def commit(self):
        self._material.commit()
        self.steps.append((*self._trial, self._tangent))

    def revert(self):
        self._material.revert()


def _case(name: str, preset: str | None, overrides: list[str]):
    case = load_case(name, preset=preset)
    if overrides:
        case = validate(
            apply_overrides(case_table(case), [parse_override(o) for o in overrides], "--set"),
            source=case.source,
            preset=preset,
        )
    return case


def measure(case, out: Path) -> list[dict]:
    """Run ``case`` with every point active; one row per Gauss point and step (see the module docstring)."""
    mesh = build.prepare(case)
    material = Recording(make_material(case, mesh.n_gauss_points))
    try:
        problem = build.problem(case, material, mesh)
        try:
            run_two_scale(problem, case.stepping, case.newton, out, checkpoint_every=10**6)
        except Exception as error:  # a run that stops past its peak still has its converged steps
            logging.warning("run stopped: %s", error)
    finally:
        material.close()
    rows = []
    F0 = np.tile(np.eye(2), (mesh.n_gauss_points, 1, 1))
    P0 = np.tile(build.initial_stress(case), (mesh.n_gauss_points, 1, 1))
    previous = (F0, P0, None)
    ratio_max = stress_ratio(P0)
    for step, (F, P, A) in enumerate(material.steps, start=1):
        F_c, P_c, A_c = previous
        dF = F - F_c
        ratio = stress_ratio(P)
        forecast = relative_error(P, P_c + apply(A_c, dF)) if A_c is not None else np.full(len(P), np.nan)
        within = relative_error(P, P_c + apply(A, dF)) if A is not None else np.full(len(P), np.nan)
        for g in range(len(P)):
            rows.append(
                {
                    "step": step,
                    "gp": g,
                    "dF": float(np.abs(dF[g]).max()),
                    "forecast_error": float(forecast[g]),
                    "step_error": float(within[g]),
                    "ratio": float(ratio[g]),
                    "ratio_max": float(ratio_max[g]),
                    "unloading": bool(ratio[g] < ratio_max[g]),
                }
            )
        ratio_max = np.maximum(ratio_max, ratio)
        previous = (F, P, A)
    return rows


def report_measure(rows: list[dict]) -> None:
    """Print the forecast error per step and how it splits by the indicators."""
    steps = sorted({r["step"] for r in rows})
    print("step  max|dF|   forecast error: median  max   | points within " + " ".join(f"{t:g}" for t in TOLERANCES))
    for s in steps:
        these = [r for r in rows if r["step"] == s and np.isfinite(r["forecast_error"])]
        if not these:
            continue
        e = np.array([r["forecast_error"] for r in these])
        within = " ".join(f"{int((e <= t).sum()):3d}" for t in TOLERANCES)
        dF = max(r["dF"] for r in rows if r["step"] == s)
        print(f"{s:4d}  {dF:.2e}  {np.median(e):20.3g}  {e.max():.3g} | {within}   of {len(these)}")
    usable = [r for r in rows if np.isfinite(r["forecast_error"])]
    for label, test in (
        ("unloading (q/p below its largest)", lambda r: r["unloading"]),
        ("loading (q/p at a new largest)", lambda r: not r["unloading"]),
        ("step itself linear (step error <= 0.01)", lambda r: r["step_error"] <= 0.01),
        ("step itself not linear", lambda r: not r["step_error"] <= 0.01),
    ):
        e = np.array([r["forecast_error"] for r in usable if test(r)])
        if len(e):
            shares = " ".join(f"{100 * float((e <= t).mean()):5.1f}%" for t in TOLERANCES)
            print(f"{label:42s} n={len(e):4d} median {np.median(e):.3g}  within {shares}")


def _totals(path: Path) -> dict:
    run = read_run(path / "run.h5", checkpoint=False)
    return {
        "rev_runs": int(np.sum(run.column("rev_runs"))),
        "dem_steps": int(np.sum(run.column("dem_steps"))),
        "steps": run.n_records - 1,
        "status": run.status,
    }


def _force_curve(run, set_name: str) -> tuple[np.ndarray, np.ndarray]:
    """(load factors, |platen force|) from record 1 on."""
    forces = run.forces(set_name)[1:]  # one row per record, the reference's NaN first
    return run.column("load_factor")[1:], np.linalg.norm(forces, axis=1)


def compare(case, out: Path, folders: list[Path] | None = None) -> None:
    """Run ``case`` off and on into out/off and out/on (or read the run folders ``folders``, off then on) and
    print what selective changes (module docstring); wall times: the runs' own (run.h5's, summed)."""
    folders = folders or [out / "off", out / "on"]
    made = (folders[0] / "run.h5").is_file() and (folders[1] / "run.h5").is_file()
    for folder, enabled in zip(folders, (False, True), strict=True):
        if made:
            break
        table = case_table(case)
        table["selective"]["enabled"] = enabled
        run_case(validate(table, source=case.source), folder, with_direct=False, plots=False)
    walls = {}
    for label, folder in zip(("off", "on"), folders, strict=True):
        walls[label] = float(np.sum(read_run(folder / "run.h5", checkpoint=False).column("wall_time")))
    totals = {label: _totals(folder) for label, folder in zip(("off", "on"), folders, strict=True)}
    for label in walls:
        t = totals[label]
        print(
            f"{label:3s}: {t['steps']} steps ({t['status']}), {t['rev_runs']} REV runs, {t['dem_steps']} DEM steps, "
            f"{walls[label]:.1f} s"
        )
    off, on = (read_run(folder / "run.h5", checkpoint=False) for folder in folders)
    platen = case.platen().set
    lam_off, f_off = _force_curve(off, platen)
    lam_on, f_on = _force_curve(on, platen)
    common = lam_on[lam_on <= lam_off[-1]]
    reference = np.interp(common, lam_off, f_off)
    deviation = np.abs(np.interp(common, lam_on, f_on) - reference) / np.maximum(np.abs(reference), 1e-300)
    print(
        f"DEM steps off/on {totals['off']['dem_steps'] / max(totals['on']['dem_steps'], 1):.2f}x, "
        f"REV runs off/on {totals['off']['rev_runs'] / max(totals['on']['rev_runs'], 1):.2f}x, "
        f"wall off/on {walls['off'] / walls['on']:.2f}x"
    )
    print(f"platen force: max relative deviation {deviation.max():.3g} over {len(common)} steps of the on run")
    last = min(off.n_records, on.n_records) - 1
    if np.isclose(off.column("load_factor")[last], on.column("load_factor")[last]):
        P_off, P_on = off.P[last], on.P[last]
        scale = np.abs(P_off).max()
        print(f"Gauss-point P at load {off.column('load_factor')[last]:.4g}: max deviation "
              f"{np.abs(P_on - P_off).max() / scale:.3g} of max |P|")  # fmt: skip
    active = on.column("active_points")
    if active is not None:
        print("active points per step (on): " + " ".join(str(int(a)) for a in active[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=("measure", "compare"))
    parser.add_argument("case", nargs="?", default="biaxial-drained-rough")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--out", type=Path, default=None, help="where the runs go (default: a temporary folder)")
    parser.add_argument("--runs", type=Path, nargs=2, metavar=("OFF", "ON"), help="compare: these run folders")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    case = _case(args.case, args.preset, args.set)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        if args.what == "measure":
            rows = measure(case, out / "measure")
            report_measure(rows)
            with open(out / "measure.csv", "w", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)
            print(f"per point and step: {out / 'measure.csv'}")
        else:
            compare(case, out, args.runs)


if __name__ == "__main__":
    main()
