"""What every view of ``cases inspect`` shares: the view record, and the run folder read with one-line errors.

A view is a name, a one-line summary (``cases inspect --help`` lists them), its options and a function
from the run folder and the parsed options to the lines it prints. The run folder is read here: a folder
without run.h5, a run file that cannot be read, or a view that needs a checkpoint the run lacks is a
``RunFolderError`` (the CLI prints one line and exits with status 2).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cases.errors import CaseError, RunFolderError
from coupling.errors import RunFileError
from coupling.runfile import RunData, read_run

RUN_FILE = "run.h5"


@dataclass(frozen=True)
class View:
    """One view: ``options`` adds its options to its parser, ``show`` returns the lines it prints (its
    docstring is the view's description in ``cases inspect RUN_FOLDER VIEW --help``)."""

    name: str
    summary: str
    options: Callable[[argparse.ArgumentParser], None]
    show: Callable[[Path, argparse.Namespace], list[str]]

    @property
    def description(self) -> str:
        return " ".join((self.show.__doc__ or self.summary).split())


def run_file(folder: Path) -> Path:
    """The run file of ``folder``, or RunFolderError naming what is there instead."""
    folder = Path(folder)
    path = folder / RUN_FILE
    if path.is_file():
        return path
    partial = folder.with_name(folder.name + ".partial")
    if (partial / RUN_FILE).is_file():
        raise RunFolderError(f"{folder}: no {RUN_FILE}; the unfinished run is {partial}: inspect that folder")
    raise RunFolderError(f"{folder}: no {RUN_FILE} (not a run folder of `python3 -m cases run`)")


def read(folder: Path, *, checkpoint: bool = False) -> RunData:
    """The run of ``folder`` (its REV states only with ``checkpoint``)."""

    try:
        return read_run(run_file(folder), checkpoint=checkpoint)
    except RunFileError as error:
        raise RunFolderError(str(error)) from None


def with_checkpoint(folder: Path, view: str) -> RunData:
    """The run of ``folder`` with its checkpoint, which the view ``view`` needs (RunFolderError without)."""
    run = read(folder, checkpoint=True)
    if run.checkpoint is None:
        raise RunFolderError(
            f"{folder}: run.h5 has no checkpoint, which the {view} view needs (the run stopped before its first "
            "step was saved)"
        )
    return run


def case_of(folder: Path):
    """The resolved case of the run folder (its config.toml), as a CaseConfig."""

    from cases.figures import run_case_of  # loads matplotlib: only for the views that need the case

    return run_case_of(folder)


def points(text: str, n_points: int) -> list[int]:
    """The Gauss points of a comma-separated list ("" for every one of the n_points), checked."""
    if not text:
        return list(range(n_points))
    try:
        chosen = sorted({int(part) for part in text.split(",") if part.strip()})
    except ValueError:
        raise CaseError(f"--only {text!r}: expected comma-separated Gauss point numbers, e.g. 0,5") from None
    wrong = [g for g in chosen if not 0 <= g < n_points]
    if wrong:
        raise CaseError(f"--only {text!r}: Gauss point(s) {wrong} do not exist (0 to {n_points - 1})")
    return chosen


def numbers(text: str, option: str) -> list[int]:
    """Positive whole numbers from a comma-separated list (an option's value), checked."""
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise CaseError(f"{option} {text!r}: expected comma-separated positive whole numbers, e.g. 1,10,100")
    return values


def positive(value: float, option: str) -> float:
    """``value`` when > 0, else CaseError naming ``option``."""
    if not value > 0:
        raise CaseError(f"{option} {value!r}: expected a positive number")
    return value
