"""Figures of one run folder (``plot RUN_DIR``) and the paper's figures with a report (``figures``)."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from cases import plots
from cases.config import CaseConfig, build_rev_spec, load_case
from cases.results import Curve, deviation, direct_curve, fem_curve
from coupling.runfile import RunData, read_run

logger = logging.getLogger(__name__)
PAPER_CASES = ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained")


def run_case_of(folder: Path) -> CaseConfig:
    folder = Path(folder)
    config = folder / "config.toml"
    if not config.is_file():
        from cases.errors import CaseError

        raise CaseError(f"{folder} is not a run folder: no config.toml")
    return load_case(config)


def read_folder_run(folder: Path) -> RunData | None:
    """The run of a run folder (read once, without its REV states), or None when it has no run.h5."""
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


def plot_run(folder: Path, run: RunData | None = None) -> list[Path]:
    """Write the figures of one run folder (``run``: its run.h5, if already in memory); returns their paths."""
    folder = Path(folder)
    case = run_case_of(folder)
    run = run if run is not None else read_folder_run(folder)
    curves = curves_of(folder, case, run=run)
    ordered = [c for k in ("fem", "direct") if (c := curves.get(k)) is not None]
    written: list[Path] = []
    if not ordered:
        return written
    title = case.title()
    kind = case.direct.path
    if kind == "oedometer":
        written.append(plots.fig2_oedometer(ordered, title, folder / "fig2-oedometer.png"))
    elif kind == "drained":
        written.append(plots.fig3_drained(ordered, title, folder / "fig3-drained.png"))
    elif kind == "undrained":
        written.append(plots.fig4_undrained(ordered, title, folder / "fig4-undrained.png"))
        if "fem" in curves:
            written.append(plots.area_check([curves["fem"]], title, folder / "area.png"))
    if "fem" in curves and not case.homogeneous:
        written.append(_maps(folder, case, curves["fem"], run))
    return written


def _maps(folder: Path, case: CaseConfig, curve: Curve, run: RunData) -> Path:
    from cases.build import make_mesh

    steps = list(case.output.field_steps) or [len(run.u) // 2, len(run.u) - 1]
    return plots.field_maps(
        make_mesh(case), run.u, run.F, run.void_ratio, steps, curve.eps_a, case.title(), folder / "fields.png"
    )


# ----------------------------------------------------------------------------------------------
# make figures: the four paper tests at the paper's sizes, Fig. 1, and REPORT.md
# ----------------------------------------------------------------------------------------------
def run_numbers(folder: Path, run: RunData | None = None) -> dict:
    """Wall time, REV runs and DEM steps of a finished run (from run.h5, ``run`` if already read, and direct.h5)."""
    folder = Path(folder)
    numbers: dict = {}
    run = run if run is not None else read_folder_run(folder)
    if run is not None:
        for name in ("wall_time", "rev_runs", "saved_runs", "dem_steps", "iterations"):
            value = run.column(name)
            if value is not None:
                numbers[name] = float(np.nansum(value))
        numbers["steps"] = run.n_records - 1
        numbers["status"] = run.status
    if (folder / "direct.h5").is_file():
        import h5py

        with h5py.File(folder / "direct.h5", "r") as h5:
            numbers["direct_wall_time"] = float(h5.attrs.get("wall_time", np.nan))
    return numbers


def figures(
    out: Path,
    *,
    preset: str | None = None,
    overrides: tuple = (),
    workers: int | None = None,
    cache_dir: Path | None = None,
) -> Path:
    """Run (or reuse) the four paper cases under ``out``, draw Figs. 1-4 and write REPORT.md."""
    from cases.runner import run_case, with_workers

    out = Path(out)
    folders: dict[str, Path] = {}
    runs: dict[str, RunData | None] = {}
    cases: dict[str, CaseConfig] = {}
    for name in PAPER_CASES:
        case = with_workers(load_case(name, preset=preset, overrides=overrides), workers)
        cases[name] = case
        folder = out / name
        run = read_folder_run(folder)
        if run is not None and run.status in ("complete", "stopped"):
            logger.info("reusing the finished run %s", folder)
        else:
            resume = (out / f"{name}.partial" / "run.h5").is_file()
            t0 = time.perf_counter()
            run_case(case, folder, resume=resume, cache_dir=cache_dir)
            logger.info("%s done in %.0f s", name, time.perf_counter() - t0)
            run = read_folder_run(folder)
        folders[name], runs[name] = folder, run
    # Titles and captions from each run's own resolved case (a reused run may have had overrides).
    cases = {name: run_case_of(folder) for name, folder in folders.items()}
    fig = {}
    c_oed = curves_of(folders["oedometer"], cases["oedometer"], "FEM x DEM", runs["oedometer"])
    fig["fig2"] = plots.fig2_oedometer(list(c_oed.values()), cases["oedometer"].title(), out / "fig2-oedometer.png")
    lub = curves_of(
        folders["biaxial-drained-lubricated"],
        cases["biaxial-drained-lubricated"],
        "FEM x DEM, lubricated platen",
        runs["biaxial-drained-lubricated"],
    )
    rough = curves_of(
        folders["biaxial-drained-rough"],
        cases["biaxial-drained-rough"],
        "FEM x DEM, rough platen",
        runs["biaxial-drained-rough"],
    )
    drained = [lub["fem"], rough["fem"], lub["direct"]]
    fig["fig3"] = plots.fig3_drained(
        drained,
        cases["biaxial-drained-lubricated"]
        .title()
        .replace("biaxial-drained-lubricated", "lubricated and rough platens"),
        out / "fig3-drained.png",
    )
    c_und = curves_of(folders["biaxial-undrained"], cases["biaxial-undrained"], "FEM x DEM", runs["biaxial-undrained"])
    fig["fig4"] = plots.fig4_undrained(
        list(c_und.values()), cases["biaxial-undrained"].title(), out / "fig4-undrained.png"
    )
    fig["maps"] = _maps(
        folders["biaxial-drained-rough"], cases["biaxial-drained-rough"], rough["fem"], runs["biaxial-drained-rough"]
    )
    fig["maps"] = _copy(fig["maps"], out / "fields-rough.png")
    fig["fig1"] = fig1_rev(cases["biaxial-drained-lubricated"], out / "fig1-rev.png", cache_dir=cache_dir)
    numbers = {name: run_numbers(folder, runs[name]) for name, folder in folders.items()}
    report = write_report(out, cases, numbers, fig, c_oed, lub, rough, c_und)
    logger.info("report %s", report)
    return report


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(Path(src).read_bytes())
    return dst


def fig1_rev(case: CaseConfig, path: Path, cache_dir: Path | None = None) -> Path:
    """Fig. 1: the consolidated REV with its force chains and periodic images (yade_rev draws it)."""
    import yade_rev

    rev = yade_rev.Rev(build_rev_spec(case.rev), cache_dir=cache_dir)
    rev.restore(rev.reference)
    return Path(rev.plot_force_chains(path))


def _fmt(x: float, digits: int = 4) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def write_report(out: Path, cases, numbers, fig, c_oed, lub, rough, c_und) -> Path:
    """REPORT.md from the runs' curves and ``numbers`` (case name -> run_numbers of its folder)."""
    lines = [
        "# FEM x DEM: the paper's tests",
        "",
        "Made by `make figures` (`python3 -m cases figures --out runs/paper`). Stresses are normalised",
        "by sigma0; compression positive; q/p' with p' = -(s1+s2)/2, q = |s1-s2|.",
        "",
    ]
    rows = [
        "| case | measured | FEM x DEM | direct DEM | deviation up to peak | wall time (s) | REV runs (+shared) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]

    def cost(name):
        n = numbers[name]
        return (
            f"{_fmt(n.get('wall_time'), 4)} (+{_fmt(n.get('direct_wall_time'), 3)} direct)",
            f"{int(n.get('rev_runs', 0))} (+{int(n.get('saved_runs', 0))})",
        )

    k0f = float(np.nanmean(c_oed["fem"].k0[1:]))
    k0d = float(np.nanmean(c_oed["direct"].k0[1:])) if "direct" in c_oed else float("nan")
    dev = deviation(c_oed["fem"], c_oed["direct"]) if "direct" in c_oed else {}
    w, r = cost("oedometer")
    rows.append(
        f"| oedometer | mean K0 | {_fmt(k0f, 3)} | {_fmt(k0d, 3)} | "
        f"{_fmt(100 * dev.get('max_before_peak', np.nan), 2)} % | {w} | {r} |"
    )
    rows.append(
        f"| oedometer | final sigma_yy/sigma0 | {_fmt(c_oed['fem'].syy[-1] / c_oed['fem'].sigma0, 4)} | "
        f"{_fmt(c_oed['direct'].syy[-1] / c_oed['direct'].sigma0, 4) if 'direct' in c_oed else 'n/a'} | | | |"
    )
    for label, name, cv in (
        ("drained, lubricated", "biaxial-drained-lubricated", lub),
        ("drained, rough", "biaxial-drained-rough", rough),
    ):
        # the drained element test is the reference of both platens (the rough run may not carry one)
        reference = cv.get("direct", lub.get("direct"))
        pf, ef = cv["fem"].peak()
        pd, ed = reference.peak()
        vf, evf = cv["fem"].volumetric_minimum()
        vd, evd = reference.volumetric_minimum()
        homogeneous = cases[name].homogeneous  # the rough platen's field is not: no twin to compare with
        dev = deviation(cv["fem"], cv["direct"]) if homogeneous else {}
        w, r = cost(name)
        before = f"{_fmt(100 * dev.get('max_before_peak', np.nan), 2)} %" if homogeneous else "not homogeneous"
        after = (
            f"after peak: max {_fmt(100 * dev.get('max_after_peak', np.nan), 2)} %, "
            f"median {_fmt(100 * dev.get('median_after_peak', np.nan), 2)} %"
            if homogeneous
            else ""
        )
        rows.append(
            f"| {label} | peak q/p' (at eps_a) | {_fmt(pf, 4)} ({_fmt(ef, 3)}) | "
            f"{_fmt(pd, 4)} ({_fmt(ed, 3)}) | {before} | {w} | {r} |"
        )
        rows.append(
            f"| {label} | eps_a at min eps_v (min) | {_fmt(evf, 3)} ({_fmt(vf, 3)}) | "
            f"{_fmt(evd, 3)} ({_fmt(vd, 3)}) | {after} | | |"
        )
    und = c_und["fem"]
    dev = deviation(und, c_und["direct"]) if "direct" in c_und else {}
    w, r = cost("biaxial-undrained")
    rows.append(
        f"| undrained | final p'/sigma0, q/sigma0 | {_fmt(und.p[-1] / und.sigma0, 4)}, "
        f"{_fmt(und.q[-1] / und.sigma0, 4)} | "
        + (
            f"{_fmt(c_und['direct'].p[-1] / und.sigma0, 4)}, {_fmt(c_und['direct'].q[-1] / und.sigma0, 4)}"
            if "direct" in c_und
            else "n/a"
        )
        + f" | {_fmt(100 * dev.get('max_before_peak', np.nan), 2)} % | {w} | {r} |"
    )
    rows.append(f"| undrained | max abs (A-A0)/A0 | {_fmt(float(np.max(np.abs(und.eps_v))), 2)} | | | | |")
    lines += [*rows, ""]
    lines += [
        "Deviation: max over records of ||sigma_FEMxDEM - sigma_direct|| / ||sigma_direct||, up to the",
        "direct DEM's peak of q/p' (all records when it keeps rising).",
        "",
    ]
    for key, caption in (
        ("fig1", "Fig. 1: the REV and its normal contact forces (periodic images in grey)"),
        ("fig2", "Fig. 2: oedometer"),
        ("fig3", "Fig. 3: drained biaxial, lubricated and rough"),
        ("fig4", "Fig. 4: undrained biaxial"),
        ("maps", "Gauss-point fields of the rough-platen test"),
    ):
        lines += [f"## {caption}", "", f"![{caption}]({Path(fig[key]).name})", ""]
    for name in cases:
        steps = int(numbers[name].get("steps", 0))
        status = numbers[name].get("status", "?")
        ran = cases[name]  # the run's own resolved case (overrides included)
        ended = f"{status} after {steps} of {ran.loading.n_steps} steps to eps_a = {ran.loading.axial_strain:g}"
        if status == "stopped":
            ended += " (a step did not converge even after its cuts; the converged steps are shown)"
        lines += [f"- `{name}`: {ran.title()}; run {ended}"]
    path = Path(out) / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path
