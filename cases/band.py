"""The shear band of a run past its peak: its width and direction from the Gauss points' shear strain.

The rule (docs/theory/second-gradient.md, "The band of a run"): the increment of the Gauss points' shear
strain over the last ``window`` of the axial strain the run reached (a fifth by default), which must start
at or past the peak of q/p'; at the Gauss points' reference positions, averaged over strips one Gauss-point
spacing wide (sqrt(area / n_gp)) parallel to each trial direction; the band runs along the direction whose
strip profile peaks highest, and its width is that profile's full width at half its peak
(fem.localisation.band_across). ``python3 -m cases inspect RUN band`` prints it (cases.inspect_band); the
localising page and ``cases compare`` show it beside the run's other numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cases.gauss_points import gauss_positions
from cases.mechanics import shear_strain
from cases.results import Curve, run_mesh
from coupling.runfile import RunData
from fem.assembly import Assembler
from fem.errors import SettingsError
from fem.localisation import band_across

#: The share of the axial strain reached over which the shear-strain increment is taken.
WINDOW = 0.2


@dataclass(frozen=True)
class RunBand:
    """A run's band: ``width`` (length units of the case) and ``direction`` (degrees from x) or None with
    ``reason`` saying why it is not measured; ``window`` the axial strains (start, end) of the increment;
    ``position``, ``profile`` the strip profile across it (empty when not measured)."""

    width: float | None
    direction: float | None
    window: tuple[float, float]
    reason: str = ""
    position: tuple[float, ...] = ()
    profile: tuple[float, ...] = ()

    def text(self) -> str:
        """One line: the width and direction, or why there is none."""
        where = f"over eps_a {self.window[0]:.3g} to {self.window[1]:.3g}"
        if self.width is None:
            return f"no band measured {where}: {self.reason}"
        return f"band {self.width:.3g} wide, along {self.direction:.0f} degrees from x, {where}"


def run_band(case, run: RunData, curve: Curve, window: float = WINDOW) -> RunBand:
    """The band of ``run`` (of ``case``, its macroscopic ``curve`` from cases.results.fem_curve) by the
    module's rule, over the last ``window`` (0 < window < 1) of its axial strain."""
    if not 0 < window < 1:
        raise SettingsError(f"window {window!r}: expected a share of the axial strain, 0 < window < 1")
    eps_a = np.asarray(curve.eps_a)
    end = len(eps_a) - 1
    # The last record at or before the window's start: the increment spans at least the window.
    start = int(np.flatnonzero(eps_a <= (1 - window) * eps_a[end] * (1 + 1e-9))[-1:].max(initial=0))
    span = (float(eps_a[start]), float(eps_a[end]))
    peak_at = curve.peak()[1]
    if run.F is None or end < 1 or start >= end:
        return RunBand(None, None, span, "fewer than two records in the window")
    if not peak_at <= eps_a[start]:
        return RunBand(None, None, span, f"the window starts before the peak of q/p' (at eps_a {peak_at:.3g})")
    mesh = run_mesh(case, run)
    n_gp = run.F.shape[1]
    points, _ = gauss_positions(mesh.nodes, mesh.elements, mesh.element_type, run.u[:1], n_gp)
    spacing = float(np.sqrt(Assembler(mesh).reference_area / n_gp))
    increment = shear_strain(run.F[end]) - shear_strain(run.F[start])
    try:
        band = band_across(points, increment, spacing)
    except SettingsError as error:
        return RunBand(None, None, span, str(error))
    return RunBand(band.width, band.direction, span, "", tuple(band.position), tuple(band.profile))
