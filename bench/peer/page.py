"""docs/validation/peer.md from one benchmark folder (its bench-peer.md, written by bench/peer/report.py).

    PYTHONPATH=. /usr/bin/python3 -m bench.peer.page --from runs/bench-peer [--docs DIR] [--machine TEXT]

The page is the folder's table under one provenance header and a fixed description of the benchmark;
generating it again replaces it whole.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from cases.provenance import Provenance, header
from cases.validation import DOCS, shown, write_page

TABLE = "bench-peer.md"

PREAMBLE = """\
The only public code doing this job is YADE's FEMxDEM module (Ning Guo and Jidong Zhao), shipped by Debian
inside the `yade` package, with the escript FEM (`python3-escript`, finley, direct solver UMFPACK).
`bench/peer/` runs it from its installed files, nothing copied or edited: an adapter (`bench/peer/adapter.py`)
supplies the `yadeimport` module it expects, loads `simDEM.py` and `msFEM2D.py` under their own names,
replaces its `input()` prompt, refuses its broken `usePert=True`, checks its `0.yade.gz` exists, and counts
its REV runs and DEM steps through a pool around the same `multiprocessing.Pool`.

The same problem for both codes: 2 x 2 elements of order 2 (ours Q8, the peer's finley `Rectangle(order=2)`:
16 Gauss points), our 400-disc packing exported to the peer's `0.yade.gz` (the same discs, contacts, engines
and time step), 1e-3 axial strain per load step, lateral pressure sigma0, 2 worker processes of one thread each.
Lubricated platens: ours the shipped case (periodic sides), the peer its own example's conditions (it cannot tie
nodes); rough platens: the paper's quarter for both. Our side several ways (`--variants`): `default` (the
shipped case file), `peer-rate` (the peer's loading rate, 1e5 DEM steps per unit strain), `no-chord` (without
the held tangent's step chord), `elastic` (the peer's tangent), and others listed by `--help`. The reference is
the drained direct DEM of the same sample at 1e7 DEM steps per unit strain.

Per case the table gives the peer, each of our variants and the ratio ours / peer: wall time per load step and
to 0.5, 1 and 2 % axial strain (load steps only), Newton iterations, REV runs and DEM steps per step, peak
memory (PSS of the process tree), and the max relative deviation of q/p' from the slow direct DEM up to its
peak. Each side runs alone in its own child process. The targets: ours 10x faster to 2 % on the lubricated
test and 3x on the rough one, at equal or better accuracy.

    make bench-peer PEER_ARGS="--cases lubricated,rough --variants default,peer-rate,no-chord --out runs/bench-peer"
    PYTHONPATH=. /usr/bin/python3 -m bench.peer.page --from runs/bench-peer   # this page

`make bench-peer` installs `python3-escript` when it is missing; `PEER_ARGS="--discs 100 --strain 0.003"` is a
quick end-to-end check; the full run takes tens of minutes."""


def body(text: str) -> tuple[str, list[str]]:
    """The table's title (its settings) and the rest of bench-peer.md, headings without issue numbers."""
    lines = text.splitlines()
    title = lines[0].lstrip("# ").strip()
    rest = [re.sub(r"^(#+ .*?) \(issue \d+\)$", r"\1", line) for line in lines[1:]]
    return title, rest


def page(source: Path, docs: Path = DOCS, machine: str | None = None, note: str | None = None) -> Path:
    """Write docs/validation/peer.md from SOURCE/bench-peer.md."""
    table = Path(source) / TABLE
    if not table.is_file():
        raise FileNotFoundError(f"{source}: no {TABLE}; expected the --out folder of `python3 -m bench.peer`")
    made = Provenance.read(source, [table], machine)
    title, rest = body(table.read_text())
    lines = [
        "# Side by side with YADE's own FEMxDEM",
        "",
        header(f"python3 -m bench.peer.page --from {shown(source)}", (shown(source), made)),
        "",
        *([note, ""] if note else []),
        PREAMBLE,
        "",
        "## The table",
        "",
        f"Settings: {title.split(': ', 1)[-1]}.",
        *rest,
    ]
    return write_page(docs / "peer.md", lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m bench.peer.page", description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="source", type=Path, required=True, help="a benchmark's --out folder")
    parser.add_argument("--docs", type=Path, default=DOCS)
    parser.add_argument("--machine", help="the machine of results stored without a provenance.json")
    parser.add_argument("--note", help="one line under the header (how the table's runs were made)")
    args = parser.parse_args(argv)
    try:
        path = page(args.source, args.docs, args.machine, args.note)
    except FileNotFoundError as error:
        print(f"bench-peer: error: {error}", file=sys.stderr)
        return 2
    print(f"bench-peer: wrote {shown(path)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
