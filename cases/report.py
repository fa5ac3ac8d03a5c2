"""The paper's report (``python3 -m cases figures``): the four tests at the paper's sizes, Figs. 1-4, REPORT.md.

Above the runner: it runs (or reuses) one folder per case through cases.runner, draws the paper's
figures from them and writes REPORT.md. Each case's rows of the report's table come from the
function of its kind (its direct-DEM path) in :data:`ROWS`: a fifth case adds one function.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cases import direct, plots
from cases.config import CaseConfig, load_case
from cases.figures import curves_of, field_maps, read_folder_run, run_case_of
from cases.provenance import Provenance, header
from cases.results import Curve, deviation, stabilised_steps
from cases.run_folder import RunStopped
from cases.runner import run_case, with_workers
from coupling.runfile import RunData

logger = logging.getLogger(__name__)
#: The paper's tests: case name -> (its label in the report's table, its FEM x DEM curve's label).
PAPER_CASES = {
    "oedometer": ("oedometer", "FEM x DEM"),
    "biaxial-drained-lubricated": ("drained, lubricated", "FEM x DEM, lubricated platen"),
    "biaxial-drained-rough": ("drained, rough", "FEM x DEM, rough platen"),
    "biaxial-undrained": ("undrained", "FEM x DEM"),
}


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
        iterations = run.column("iterations")
        if iterations is not None and len(iterations) > 1:
            numbers["newton_median"] = float(np.median(iterations[1:]))
            numbers["newton_max"] = float(np.max(iterations[1:]))
        kept = run.column("noise_floor")
        numbers["kept"] = int(np.sum(kept[1:])) if kept is not None else 0
        residual = run.column("residual")
        if residual is not None and len(residual) > 1:
            numbers["worst_residual"] = float(np.nanmax(residual[1:]))
        numbers.update(stabilised_steps(run))
    if (folder / "direct.h5").is_file():
        import h5py

        with h5py.File(folder / "direct.h5", "r") as h5:
            numbers["direct_wall_time"] = float(h5.attrs.get("wall_time", np.nan))
    return numbers


@dataclass(frozen=True)
class Entry:
    """One paper case in the report: its run folder, its own resolved case, its curves and its cost."""

    name: str
    label: str
    folder: Path
    case: CaseConfig
    curves: dict[str, Curve]
    numbers: dict
    run: RunData | None = None

    @property
    def fem(self) -> Curve:
        return self.curves["fem"]

    def cost(self) -> str:
        """The cost cells of the table: wall time, REV runs, Newton iterates per step (median, max) and
        the steps that kept their best iterate after a stall (the worst committed residual)."""
        n = self.numbers
        return (
            f"{_fmt(n.get('wall_time'), 4)} (+{_fmt(n.get('direct_wall_time'), 3)} direct) | "
            f"{int(n.get('rev_runs', 0))} (+{int(n.get('saved_runs', 0))}) | "
            f"{_fmt(n.get('newton_median'), 3)}, {_fmt(n.get('newton_max'), 3)} | {int(n.get('kept', 0))} "
            f"({_fmt(n.get('worst_residual'), 2)})"
        )


def entry(name: str, folder: Path, run: RunData | None = None) -> Entry:
    """The report's entry of the paper case ``name`` from its finished run folder (``run``: its run.h5, if read)."""
    # Titles and captions from each run's own resolved case (a reused run may have had overrides).
    label, curve_label = PAPER_CASES[name]
    case = run_case_of(folder)
    run = run if run is not None else read_folder_run(folder)
    return Entry(name, label, folder, case, curves_of(folder, case, curve_label, run), run_numbers(folder, run), run)


#: The empty cost cells (wall time, REV runs, Newton, best iterate kept) that end a case's second row.
BLANK = "| | | | |"


def _fmt(x: float | None, digits: int = 4) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def _pct(dev: dict, key: str) -> str:
    return f"{_fmt(100 * dev.get(key, np.nan), 2)} %"


def _up_to_peak(e: Entry, fem: Curve, dev: dict) -> str:
    """The deviation cell: ``dev`` (the direct DEM's deviation, {} without one) and, when the run has it, the
    deviation from its relaxed twin."""
    cell = _pct(dev, "max_before_peak")
    if "twin" in e.curves:
        cell += f" (relaxed twin: {_pct(deviation(fem, e.curves['twin']), 'max_before_peak')})"
    return cell


# ----------------------------------------------------------------------------------------------
# The report's rows, one function per kind of case (its direct-DEM path)
# ----------------------------------------------------------------------------------------------
def oedometer_rows(e: Entry, ref: Curve | None) -> list[str]:
    """Mean K0 and the final vertical stress."""
    fem = e.fem
    k0d = float(np.nanmean(ref.k0[1:])) if ref is not None else float("nan")
    dev = deviation(fem, ref) if ref is not None else {}
    final = _fmt(ref.syy[-1] / ref.sigma0, 4) if ref is not None else "n/a"
    cost = e.cost()
    return [
        f"| {e.label} | mean K0 | {_fmt(float(np.nanmean(fem.k0[1:])), 3)} | {_fmt(k0d, 3)} | "
        f"{_up_to_peak(e, fem, dev)} | {cost} |",
        f"| {e.label} | final sigma_yy/sigma0 | {_fmt(fem.syy[-1] / fem.sigma0, 4)} | {final} | {BLANK}",
    ]


def drained_rows(e: Entry, ref: Curve | None) -> list[str]:
    """The peak of q/p' and the volumetric minimum; the deviation only when the field is homogeneous."""
    pf, ef = e.fem.peak()
    pd, ed = ref.peak() if ref is not None else (np.nan, np.nan)
    vf, evf = e.fem.volumetric_minimum()
    vd, evd = ref.volumetric_minimum() if ref is not None else (np.nan, np.nan)
    homogeneous = e.case.homogeneous and ref is not None  # the rough platen's field is not: no twin
    dev = deviation(e.fem, ref) if homogeneous else {}
    before = _up_to_peak(e, e.fem, dev) if homogeneous else "not homogeneous"
    after = (
        f"after peak: max {_pct(dev, 'max_after_peak')}, median {_pct(dev, 'median_after_peak')}" if homogeneous else ""
    )
    cost = e.cost()
    return [
        f"| {e.label} | peak q/p' (at eps_a) | {_fmt(pf, 4)} ({_fmt(ef, 3)}) | "
        f"{_fmt(pd, 4)} ({_fmt(ed, 3)}) | {before} | {cost} |",
        f"| {e.label} | eps_a at min eps_v (min) | {_fmt(evf, 3)} ({_fmt(vf, 3)}) | "
        f"{_fmt(evd, 3)} ({_fmt(vd, 3)}) | {after} {BLANK}",
    ]


def undrained_rows(e: Entry, ref: Curve | None) -> list[str]:
    """The final stress state and the largest area change."""
    und = e.fem
    dev = deviation(und, ref) if ref is not None else {}
    direct = f"{_fmt(ref.p[-1] / und.sigma0, 4)}, {_fmt(ref.q[-1] / und.sigma0, 4)}" if ref is not None else "n/a"
    cost = e.cost()
    return [
        f"| {e.label} | final p'/sigma0, q/sigma0 | {_fmt(und.p[-1] / und.sigma0, 4)}, "
        f"{_fmt(und.q[-1] / und.sigma0, 4)} | {direct} | {_up_to_peak(e, und, dev)} | {cost} |",
        f"| {e.label} | max abs (A-A0)/A0 | {_fmt(float(np.max(np.abs(und.eps_v))), 2)} | | {BLANK}",
    ]


#: The rows of a case, by its direct-DEM path.
ROWS: dict[str, Callable[[Entry, Curve | None], list[str]]] = {
    "oedometer": oedometer_rows,
    "drained": drained_rows,
    "undrained": undrained_rows,
}


def table_rows(entries: dict[str, Entry]) -> list[str]:
    """The report's table. A case without its own direct DEM (the rough platen may not carry one) is
    compared with the first homogeneous case of its path that has one (the element test)."""
    references: dict[str, Curve] = {}
    for e in entries.values():
        if e.case.homogeneous and "direct" in e.curves:
            references.setdefault(e.case.direct.path, e.curves["direct"])
    rows = [
        "| case | measured | FEM x DEM | direct DEM | deviation up to peak | wall time (s) | REV runs (+shared) "
        "| Newton per step (median, max) | best iterate kept (worst residual) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for e in entries.values():
        rows += ROWS[e.case.direct.path](e, e.curves.get("direct", references.get(e.case.direct.path)))
    return rows


# ----------------------------------------------------------------------------------------------
# make figures
# ----------------------------------------------------------------------------------------------
def _run_or_reuse(name: str, out: Path, case: CaseConfig, cache_dir: Path | None) -> Entry:
    """The report's entry of one case: its finished run folder under ``out``, run (or resumed) if need be."""
    folder = out / name
    run = read_folder_run(folder)
    if run is not None and run.status in ("complete", "stopped"):
        logger.info("reusing the finished run %s", folder)
    else:
        resume = (out / f"{name}.partial" / "run.h5").is_file()
        t0 = time.perf_counter()
        try:  # a folder without a finished run (direct DEM only, say) is the report's to replace
            run_case(case, folder, resume=resume, cache_dir=cache_dir, force=not resume)
        except RunStopped as stopped:  # published: its converged steps are reported
            logger.warning("%s", stopped)
        logger.info("%s done in %.0f s", name, time.perf_counter() - t0)
        run = read_folder_run(folder)
    add_twin(folder, cache_dir)
    return entry(name, folder, run)


def add_twin(folder: Path, cache_dir: Path | None) -> None:
    """The relaxed twin (cases.direct.TWIN_FILE) of a homogeneous run whose REVs relax after every step: its
    direct DEM at the run's own settings, relaxed before every record, one record per load step. A run that
    does not relax (the shipped cases) loads as its direct DEM does: that one is its twin."""
    ran = run_case_of(folder)
    relaxes = ran.rev_spec.quasi_static.relaxes
    if not (ran.homogeneous and relaxes) or ran.direct.path == "none" or (folder / direct.TWIN_FILE).is_file():
        return
    twin = replace(ran, direct=replace(ran.direct, relax=True, n_records=ran.loading.n_steps))
    logger.info("%s: the relaxed twin of its direct DEM", folder.name)
    direct.save(direct.run(twin, cache_dir=cache_dir), folder, direct.TWIN_FILE)


def figures(
    out: Path,
    *,
    preset: str | None = None,
    overrides: tuple = (),
    workers: int | None = None,
    cache_dir: Path | None = None,
) -> Path:
    """Run (or reuse) the four paper cases under ``out``, draw Figs. 1-4 and write REPORT.md."""
    out = Path(out)
    entries: dict[str, Entry] = {}
    for name in PAPER_CASES:
        case = with_workers(load_case(name, preset=preset, overrides=overrides), workers)
        entries[name] = _run_or_reuse(name, out, case, cache_dir)
    report = write_report(out, entries, paper_figures(out, entries, cache_dir))
    logger.info("report %s", report)
    return report


def paper_figures(out: Path, entries: dict[str, Entry], cache_dir: Path | None = None) -> dict[str, Path]:
    """Figs. 1-4 and the rough platen's maps, from the four runs."""
    oed, lub, rough, und = (entries[name] for name in PAPER_CASES)
    both = lub.case.title().replace(lub.name, "lubricated and rough platens")
    return {
        "fig2": plots.fig2_oedometer(list(oed.curves.values()), oed.case.title(), out / "fig2-oedometer.png"),
        "fig3": plots.fig3_drained(
            [lub.fem, rough.fem, lub.curves["direct"], *([lub.curves["twin"]] if "twin" in lub.curves else [])],
            both,
            out / "fig3-drained.png",
        ),
        "fig4": plots.fig4_undrained(list(und.curves.values()), und.case.title(), out / "fig4-undrained.png"),
        "maps": field_maps(rough.folder, rough.case, rough.fem, out / "fields-rough.png", run=rough.run),
        "fig1": fig1_rev(lub.case, out / "fig1-rev.png", cache_dir=cache_dir),
    }


def fig1_rev(case: CaseConfig, path: Path, cache_dir: Path | None = None) -> Path:
    """Fig. 1: the consolidated REV with its force chains and periodic images (yade_rev draws it)."""
    import yade_rev

    rev = yade_rev.Rev(case.rev_spec, cache_dir=cache_dir)
    rev.restore(rev.reference)
    return Path(rev.plot_force_chains(path))


CAPTIONS = (
    ("fig1", "Fig. 1: the REV and its normal contact forces (periodic images in grey)"),
    ("fig2", "Fig. 2: oedometer"),
    ("fig3", "Fig. 3: drained biaxial, lubricated and rough"),
    ("fig4", "Fig. 4: undrained biaxial"),
    ("maps", "Gauss-point fields of the rough-platen test"),
)


def _ending(e: Entry) -> str:
    steps, status = int(e.numbers.get("steps", 0)), e.numbers.get("status", "?")
    ran = e.case
    # A run whose steps are sized by its Gauss points (or cut) takes more steps than the loading's n_steps.
    ended = (
        f"{status} at eps_a = {float(e.fem.eps_a[-1]):.4g} after {steps} steps "
        f"({ran.loading.n_steps} asked, to eps_a = {ran.loading.axial_strain:g})"
    )
    if status == "stopped":
        ended += " (a step did not converge even after its cuts; the converged steps are shown)"
    return f"- `{e.name}`: {ran.title()}; run {ended}"


def write_report(out: Path, entries: dict[str, Entry], fig: dict[str, Path]) -> Path:
    """REPORT.md and its provenance.json: the table, the figures with their captions, how each run ended."""
    made = Provenance.now()
    made.write(out)
    lines = [
        "# FEM x DEM: the paper's tests",
        "",
        header(f"python3 -m cases figures --out {out}", ("the run folders beside this report", made)),
        "",
        "Stresses are normalised by sigma0; compression positive; q/p' with p' = -(s1+s2)/2, q = |s1-s2|.",
        "",
        *table_rows(entries),
        "",
        "Deviation: max over records of ||sigma_FEMxDEM - sigma_direct|| / ||sigma_direct||, up to the",
        "direct DEM's peak of q/p' (all records when it keeps rising). The direct DEM loads continuously, as",
        "the paper's and as REVs that do not relax (the shipped settings). For a run whose REVs relax after",
        "every step the report adds its relaxed twin (relaxed before every record): the deviation from the twin",
        "is then the coupling's own, and the difference of the two is the relaxation's.",
        "",
    ]
    for key, caption in CAPTIONS:
        lines += [f"## {caption}", "", f"![{caption}]({Path(fig[key]).name})", ""]
    lines += [_ending(e) for e in entries.values()]
    path = Path(out) / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path
