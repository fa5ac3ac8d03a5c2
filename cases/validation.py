"""The validation pages (docs/validation/), generated from the results that the tools write.

    python3 -m cases.validation paper --from runs/paper             # `cases figures --out runs/paper`
    python3 -m cases.validation cross-checks --from runs/paper --native runs/crosscheck
    python3 -m cases.validation localising --from runs/loc-2x4 runs/loc-3x6   # run folders of the localising case

Each page opens with one header line naming the commit, date and machine of its results
(cases.provenance) and is rewritten whole: a second generation replaces its tables, it never adds to
them. Figures and resolved settings are copied beside the page (docs/validation/PAGE/). The study's
and the peer benchmark's pages are written by ``python3 -m bench.study page`` and
``python3 -m bench.peer.page`` (bench imports cases, not the other way round); ``make validation`` runs all.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from cases.errors import CaseError
from cases.localising_page import localising
from cases.pages import DOCS, cells, copy_into, shown, table_lines, write_page
from cases.provenance import Provenance, header
from cases.report import PAPER_CASES


# ----------------------------------------------------------------------------------------------
# The paper's tests (the REPORT.md of `cases figures`)
# ----------------------------------------------------------------------------------------------
def report_of(source: Path) -> tuple[list[str], dict[str, Path], dict[str, Path]]:
    """The lines of SOURCE/REPORT.md, its figures (name -> file) and the cases' resolved settings."""
    report = Path(source) / "REPORT.md"
    if not report.is_file():
        raise CaseError(f"{source}: no REPORT.md; expected the folder of `python3 -m cases figures --out DIR`")
    lines = report.read_text().splitlines()
    figures = {m: Path(source) / m for m in re.findall(r"!\[[^]]*\]\(([^)]+\.png)\)", "\n".join(lines))}
    missing = [str(p) for p in figures.values() if not p.is_file()]
    if missing:
        raise CaseError(f"{source}: REPORT.md shows figures that are missing: {missing}")
    configs = {}
    for name in PAPER_CASES:
        for candidate in (Path(source) / name / "config.toml", Path(source) / f"{name}.config.toml"):
            if candidate.is_file():
                configs[f"{name}.config.toml"] = candidate
                break
    return lines, figures, configs


def paper(source: Path, docs: Path = DOCS, machine: str | None = None) -> Path:
    """docs/validation/paper.md and paper/ (figures, resolved settings) from a `cases figures` folder."""
    lines, figures, configs = report_of(source)
    made = Provenance.read(source, [Path(source) / "REPORT.md", *figures.values(), *configs.values()], machine)
    copy_into({**figures, **configs}, docs / "paper")
    body = lines[next(i for i, line in enumerate(lines) if line.startswith("|")) :]
    body = [re.sub(r"\]\(([^)/]+\.png)\)", r"](paper/\1)", line) for line in body]
    page = [
        "# The paper's tests at the paper's sizes",
        "",
        header(f"python3 -m cases.validation paper --from {shown(source)}", (shown(source), made)),
        "",
        "The four tests of Nitka, Combe, Dascalu and Desrues (2011) with 400-disc REVs at the Gauss points of",
        "2 x 2 Q8 elements: the oedometer, the drained biaxial test with lubricated and with rough platens, and",
        "the undrained (isochoric) biaxial test, each beside the direct DEM of one REV on the same path. `make",
        "figures` runs them into runs/paper (it reuses finished run folders) and `make validation` rewrites this",
        "page from it. Stresses are normalised by sigma0; compression positive; q/p' with p' = -(s1+s2)/2,",
        "q = |s1-s2|.",
        "",
        *body,
        "",
        "Resolved settings of each run: " + ", ".join(f"[{n}](paper/{n})" for n in configs) + ".",
    ]
    return write_page(docs / "paper.md", page)


# ----------------------------------------------------------------------------------------------
# The cross-checks: FEM x DEM against direct DEM (from the paper's table), YADE against the native DEM
# ----------------------------------------------------------------------------------------------
def homogeneous_rows(table: list[str]) -> list[str]:
    """The paper table's rows of the homogeneous cases, in five columns: case, measured, FEM x DEM,
    direct DEM, deviation up to the peak (a case with a 'not homogeneous' row is left out)."""
    rows = [cells(r) for r in table[2:]]
    skipped = {r[0] for r in rows if "not homogeneous" in r}
    return [
        "| case | measured | FEM x DEM | direct DEM | deviation up to peak |",
        "| --- | --- | --- | --- | --- |",
        *("| " + " | ".join(r[:5]) + " |" for r in rows if r[0] not in skipped),
    ]


def native_sections(native: Path, docs: Path) -> tuple[list[str], list[Path]]:
    """The native cross-check's tables (``crosscheck-PATH.md`` of `cases crosscheck`) and their figures."""
    lines: list[str] = []
    files: list[Path] = []
    tables = sorted(Path(native).glob("crosscheck-*.md"))
    if not tables:
        raise CaseError(f"{native}: no crosscheck-*.md; expected the --out folder of `python3 -m cases crosscheck`")
    for table in tables:
        text = table.read_text().splitlines()
        title = text[0].lstrip("# ").split(": ", 1)[-1]
        lines += [f"### {title}", "", *text[1:]]
        figure = table.with_suffix(".png")
        files.append(table)
        if figure.is_file():
            copy_into({figure.name: figure}, docs / "cross-checks")
            files.append(figure)
            lines += ["", f"![YADE and the native DEM, {title}](cross-checks/{figure.name})", ""]
    return lines, files


def cross_checks(source: Path, native: Path, docs: Path = DOCS, machine: str | None = None) -> Path:
    """docs/validation/cross-checks.md from a `cases figures` folder and a `cases crosscheck` folder."""
    lines, _, _ = report_of(source)
    native_lines, native_files = native_sections(native, docs)
    made = Provenance.read(source, [Path(source) / "REPORT.md"], machine)
    made_native = Provenance.read(native, native_files, machine)
    command = f"python3 -m cases.validation cross-checks --from {shown(source)} --native {shown(native)}"
    page = [
        "# Cross-checks",
        "",
        header(command, (shown(source), made), (shown(native), made_native)),
        "",
        "## FEM x DEM against direct DEM",
        "",
        "Every homogeneous paper test is also run as one periodic REV in YADE alone under the same mixed",
        "stress/strain control (`cases/direct.py`, sigma_xy held at 0 as the periodic sides do): the curves",
        "must overlay. Deviation: max over records of ||sigma_FEMxDEM - sigma_direct|| / ||sigma_direct||, up",
        "to the direct DEM's peak of q/p' (all records when it keeps rising). The figures are on the",
        "[paper's page](paper.md).",
        "",
        *homogeneous_rows(table_lines(lines)),
        "",
        "## YADE against an independent DEM",
        "",
        "`yade_rev/native/` implements the paper's micro model again in NumPy (its own contact bookkeeping,",
        "cell kinematics and integrator; it never imports YADE). `python3 -m cases crosscheck --discs N --path",
        "PATH --out DIR` runs both engines from the same consolidated YADE sample along the same strain path",
        "and writes the table below; after a peak the two samples may rearrange differently.",
        "",
        *native_lines,
    ]
    return write_page(docs / "cross-checks.md", page)


# ----------------------------------------------------------------------------------------------
# python3 -m cases.validation
# ----------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m cases.validation", description=__doc__.splitlines()[0])
    parser.add_argument("page", choices=("paper", "cross-checks", "localising"))
    parser.add_argument("--from", dest="source", type=Path, nargs="+", required=True,
                        help="the results' folder (localising: one run folder a row)")  # fmt: skip
    parser.add_argument("--native", type=Path, help="cross-checks: the folder of `cases crosscheck`")
    parser.add_argument("--docs", type=Path, default=DOCS, help="where the pages go (default docs/validation)")
    parser.add_argument("--machine", help="the machine of results stored without a provenance.json")
    args = parser.parse_args(argv)
    try:
        if args.page != "localising" and len(args.source) > 1:
            parser.error(f"{args.page} takes one --from folder, got {len(args.source)}")
        if args.page == "paper":
            page = paper(args.source[0], args.docs, args.machine)
        elif args.page == "localising":
            page = localising(args.source, args.docs, args.machine)
        else:
            if args.native is None:
                parser.error("cross-checks needs --native DIR (the folder of `cases crosscheck`)")
            page = cross_checks(args.source[0], args.native, args.docs, args.machine)
    except CaseError as error:
        print(f"validation: error: {error}", file=sys.stderr)  # noqa: T201 (the command line's own)
        return 2
    print(f"validation: wrote {shown(page)}")  # noqa: T201 (the command line's own)
    return 0


if __name__ == "__main__":
    sys.exit(main())
