"""Replay a stopped run from its last checkpoint with Newton's iterates logged (fem at DEBUG level).

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/replay.py RUN_FOLDER OUT

Copies RUN_FOLDER to OUT.partial, marks it interrupted and resumes it with the case's own resolved
config (RUN_FOLDER/config.toml): the steps after the checkpoint are recomputed bitwise (coupling.run's
resume contract), now with every iterate's residual, line-search trial and trust-region shortening in
OUT/run.log. The copy is a new run folder; RUN_FOLDER is not touched.
"""

from __future__ import annotations

import logging
import shutil
import sys
from pathlib import Path

import h5py

from cases import cli


def replay(source: Path, out: Path, case: str, options: list[str]) -> int:
    """Copy the run folder ``source`` to OUT.partial, mark it interrupted and resume it as ``cases run CASE
    --resume`` (with ``options``) with fem at DEBUG level; the CLI's exit code. Shared with split.py."""
    stage = out.with_name(out.name + ".partial")
    if stage.exists() or out.exists():
        raise SystemExit(f"{out} or {stage} exists: choose a new OUT")
    shutil.copytree(source, stage)
    with h5py.File(stage / "run.h5", "r+") as h5:
        h5.attrs["status"] = "interrupted"
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    logging.getLogger("fem").setLevel(logging.DEBUG)
    return cli.main(["run", case, "--resume", "--out", str(out), "--no-direct", *options])


def main(argv: list[str]) -> int:
    source = Path(argv[0])
    return replay(source, Path(argv[1]), str(source / "config.toml"), [])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
