"""Branch a stopped run at its checkpoint into a new folder with other settings, to try a remedy at the
very state where it stopped (diagnosis only: the branch is not the run its settings would make from the
start, since the steps before the checkpoint were made with the old ones).

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/branch.py RUN_FOLDER OUT CASE [--set KEY=VALUE ...]
    python3 -m cases run CASE --resume --trust-states --out OUT --set KEY=VALUE ...

Writes the run's records and checkpoint (coupling.runfile) with the new settings as the run's own into
OUT.partial, with its direct.h5, so that ``cases run --resume`` with the same ``--set`` continues from the checkpoint
(bench/diagnosis/README.md, section 10).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
from pathlib import Path

from cases.config import load_case
from cases.run_folder import coupling_config, staging_dir
from coupling.runfile import read_run, write_run


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("case")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    case = load_case(args.case, overrides=args.overrides)
    stage = staging_dir(args.out)
    if stage.exists() or args.out.exists():
        raise SystemExit(f"{args.out} (or {stage}) exists: choose another folder")
    data = read_run(args.folder / "run.h5")
    if data.checkpoint is None:
        raise SystemExit(f"{args.folder}: run.h5 has no checkpoint")
    stage.mkdir(parents=True)
    write_run(stage / "run.h5", dataclasses.replace(data, config=coupling_config(case), status="running", message=""))
    if (args.folder / "direct.h5").is_file():
        shutil.copy2(args.folder / "direct.h5", stage / "direct.h5")
    print(f"{stage}: resume it with python3 -m cases run {args.case} --resume --trust-states --out {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
