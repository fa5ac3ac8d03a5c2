"""``cases inspect RUN band``: the shear band of a run past its peak (cases.band's rule)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cases.band import WINDOW, run_band
from cases.figures import run_case_of
from cases.inspect_folder import View, read
from cases.results import fem_curve


def _band_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--window", type=float, default=WINDOW, help=f"share of the axial strain (default {WINDOW})")


def show_band(folder: Path, options: argparse.Namespace) -> list[str]:
    """The run's shear band past its peak: its width at half the peak of the shear-strain increment over
    the last --window of the axial strain, its direction, and the strip profile it is measured on."""
    run = read(folder)
    case = run_case_of(folder)
    band = run_band(case, run, fem_curve(case, run, "FEM x DEM"), options.window)
    lines = [band.text()]
    if band.width is not None:
        lines += ["across the band (reference positions): position, mean shear-strain increment of the strip"]
        lines += [f"  {s:9.4f}  {p:10.4g}" for s, p in zip(band.position, band.profile, strict=True)]
    return lines


VIEWS = (View("band", "the shear band past the peak: width, direction, profile across it", _band_options, show_band),)
