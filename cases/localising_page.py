"""docs/validation/localising.md: the localising specimen, one row a run folder (``python3 -m cases.validation
localising --from RUN [RUN ...]``), e.g. its meshes with and without the second-gradient regularisation.

Each run's resolved settings, figures and numbers go into localising/LABEL/ beside the page (LABEL: its
mesh, and its regularisation and modulus when it has one); such a folder is a source too (its numbers.json stands in
for run.h5), so the page regenerates from its own folders.
"""

from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

from cases.band import run_band
from cases.errors import CaseError
from cases.figures import curves_of, read_folder_run, run_case_of, written_with_a_preset
from cases.pages import DOCS, NUMBERS, copy_into, shown, write_page
from cases.provenance import Provenance, header
from cases.report import run_numbers
from cases.run_folder import CONFIG

RULE = "../theory/second-gradient.md#the-band-of-a-run-what-cases-measures"
FIGURES = {
    "fig3-drained.png": "stress ratio and volumetric strain against axial strain",
    "fields.png": "Gauss-point fields (shear strain, void ratio)",
}


def run_summary(folder: Path) -> dict:
    """The numbers a row shows, from a run folder's run.h5 (or its numbers.json when the run file is not kept)."""
    folder = Path(folder)
    run = read_folder_run(folder)
    if run is None:
        if not (folder / NUMBERS).is_file():
            raise CaseError(f"{folder}: neither run.h5 nor {NUMBERS}; expected a run folder of `cases run`")
        return json.loads((folder / NUMBERS).read_text())
    case = run_case_of(folder)
    fem = curves_of(folder, case, run=run)["fem"]
    peak, at = fem.peak()
    keys = ("status", "steps", "wall_time", "rev_runs", "saved_runs", "newton_median", "newton_max", "kept",
            "worst_residual")  # fmt: skip
    numbers = run_numbers(folder, run)
    band = run_band(case, run, fem)
    return {
        **{k: numbers.get(k) for k in keys},
        "stabilised": numbers.get("stabilised", 0),
        "stabilising_max": numbers.get("stabilising_max", 0.0),
        "stabilising_work_share": numbers.get("stabilising_work_share", 0.0),
        "eps_reached": float(fem.eps_a[-1]),
        "peak": peak,
        "peak_eps": at,
        "band_width": band.width,
        "band_direction": band.direction,
    }


def label_of(case) -> str:
    """A run's folder name beside the page: its mesh, and its regularisation and modulus when it has one."""
    reg = case.regularisation
    mesh = f"{case.mesh.nx}x{case.mesh.ny}-{case.mesh.element}"
    return mesh if reg.kind == "none" else f"{mesh}-{reg.kind}-{reg.modulus:g}"


HEAD = [
    "| run | mesh | regularisation | solver | status | axial strain reached | steps | wall time of the steps (s) "
    "| REV runs (+shared) | Newton per step (median, max) | best iterate kept (worst residual) "
    "| stabilised steps | peak q/p' (at eps_a) | band width (direction) |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
]


def solver_of(folder: Path, case) -> str:
    """The solver column: the run's preset, or its case file's own settings for a run from before the presets."""
    table = tomllib.loads((Path(folder) / CONFIG).read_text())
    return f"preset {case.solver_preset}" if written_with_a_preset(table) else "its own (before the presets)"


def summary_row(label: str, case, n: dict, solver: str) -> str:
    """One run's row of the page's table."""
    mesh = f"{case.mesh.nx}x{case.mesh.ny} {case.mesh.element}"
    reg = case.regularisation
    regularised = "none" if reg.kind == "none" else f"{reg.kind}, modulus {reg.modulus:g}"
    share = 100 * n["stabilising_work_share"]
    stabilised = f"{n['stabilised']} (springs: {share:.3g} % of the work)" if n["stabilised"] else "0"
    worst = n.get("worst_residual") or float("nan")  # a page's numbers.json from before it was recorded
    return (
        f"| {label} | {mesh} | {regularised} | {solver} | {n['status']} | {100 * n['eps_reached']:.3g} % of "
        f"{100 * case.loading.axial_strain:.3g} % | {n['steps']} | {n['wall_time']:.0f} | {n['rev_runs']:.0f} "
        f"(+{n['saved_runs']:.0f}) | {n['newton_median']:.0f}, {n['newton_max']:.0f} | {n['kept']} ({worst:.2g}) "
        f"| {stabilised} | {n['peak']:.3f} ({n['peak_eps']:.2g}) | {_band_cell(n)} |"
    )


def _band_cell(n: dict) -> str:
    """The band column: width (degrees from x), or "not measured" (a numbers.json from before it was)."""
    if n.get("band_width") is None:
        return "not measured"
    return f"{n['band_width']:.3g} ({n['band_direction']:.0f} deg)"


def localising(sources: list[Path] | Path, docs: Path = DOCS, machine: str | None = None) -> Path:
    """docs/validation/localising.md and localising/LABEL/ (curves, fields, settings, numbers) from run folders."""
    sources = [Path(s) for s in (sources if isinstance(sources, list | tuple) else [sources])]
    target = docs / "localising"
    rows, blocks, made = [], [], []
    for source in sources:
        case = run_case_of(source)
        label = label_of(case)
        if label in (row[0] for row in rows):
            raise CaseError(f"{shown(source)}: a second run of {label}; one run a mesh and regularisation")
        numbers = run_summary(source)
        figures = {name: source / name for name in FIGURES if (source / name).is_file()}
        provenance = Provenance.read(source, [source / CONFIG, *figures.values()], machine)
        copy_into({CONFIG: source / CONFIG, **figures}, target / label)
        (target / label / NUMBERS).write_text(json.dumps(numbers, indent=1) + "\n")
        provenance.write(target / label)
        made.append((shown(source), provenance))
        rows.append((label, summary_row(label, case, numbers, solver_of(source, case))))
        blocks += [f"### {label}", "", f"{case.title()}.", ""]
        blocks += [
            f"![{label}: {caption}](localising/{label}/{name})\n"
            for name, caption in FIGURES.items()
            if name in figures
        ]
        blocks += [f"Resolved settings: [config.toml](localising/{label}/{CONFIG}); the numbers: "
                   f"[{NUMBERS}](localising/{label}/{NUMBERS}).", ""]  # fmt: skip
    for stale in (p for p in target.iterdir() if p.name not in {label for label, _ in rows}):
        # What an earlier generation showed and this one does not.
        shutil.rmtree(stale) if stale.is_dir() else stale.unlink()
    command = "python3 -m cases.validation localising --from " + " ".join(shown(s) for s in sources)
    page = [
        "# A specimen that localises",
        "",
        header(command, *made),
        "",
        "The full 1 x 2 specimen of `cases/biaxial-drained-localising.toml`: rough platens at both ends, lateral",
        "pressure sigma0 on both sides, a different 100-disc sample at every Gauss point. Shear strain gathers",
        "into a band through the centre, dilating; without a regularised continuum its width follows the mesh",
        "(the case file's mesh is 4x8 Q8, `--preset medium` 3x6, `--preset coarse` 2x4). The band's width is",
        f"measured by the rule of [the second-gradient page]({RULE}) (`python3 -m cases inspect RUN band`).",
        "`python3 -m cases.validation localising --from RUN [RUN ...]` shows runs of your own here.",
        "",
        *HEAD,
        *(row for _, row in rows),
        "",
        *blocks,
    ]
    return write_page(docs / "localising.md", page)
