"""Macroscopic curves of a run, in soil-mechanics convention, from run.h5 (a coupling.runfile.RunData) and direct.h5.

Code keeps tension positive; curves use compression positive (DESIGN.md, Conventions):
p' = -(s1 + s2) / 2, q = |s1 - s2| (s1, s2 principal Cauchy stresses), eps_a = -(H - H0) / H0,
eps_v = (A - A0) / A0 (dilation positive), stresses divided by sigma0 where a plot asks for it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy import ndarray

from cases.mechanics import principal

if TYPE_CHECKING:
    from coupling.runfile import RunData

logger = logging.getLogger(__name__)


@dataclass
class Curve:
    """One loading path. Arrays are per record (record 0 is the consolidated reference state).

    Attributes:
        eps_a: (n,) axial strain, compression positive.
        eps_v: (n,) volumetric strain (A - A0) / A0, dilation positive.
        cauchy: (n, 2, 2) macroscopic Cauchy stress, tension positive.
        kept: (n,) bool, the records of steps accepted at their best iterate after a stall (the figures
            mark them); empty for a curve without solver (the direct DEM).
        stabilising: (n,) the relative stabilising force of each record's step (0: not stabilised,
            fem.NewtonSettings.stabilisation; the figures mark them); empty as ``kept``.
    """

    label: str
    eps_a: ndarray
    eps_v: ndarray
    cauchy: ndarray
    sigma0: float
    extra: dict = field(default_factory=dict)
    kept: ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    stabilising: ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def p(self) -> ndarray:
        s1, s2 = principal(self.cauchy)
        return -(s1 + s2) / 2

    @property
    def q(self) -> ndarray:
        s1, s2 = principal(self.cauchy)
        return np.abs(s1 - s2)

    @property
    def ratio(self) -> ndarray:
        """Deviatoric stress ratio q / p'."""
        return self.q / self.p

    @property
    def syy(self) -> ndarray:
        """Vertical stress, compression positive."""
        return -self.cauchy[:, 1, 1]

    @property
    def sxx(self) -> ndarray:
        return -self.cauchy[:, 0, 0]

    @property
    def k0(self) -> ndarray:
        """sigma_xx / sigma_yy."""
        return self.cauchy[:, 0, 0] / self.cauchy[:, 1, 1]

    def peak(self) -> tuple[float, float]:
        """(peak q/p', eps_a at the peak), records after the reference only."""
        r = self.ratio[1:]
        if r.size == 0:
            return float("nan"), float("nan")
        i = int(np.nanargmax(r)) + 1
        return float(self.ratio[i]), float(self.eps_a[i])

    def volumetric_minimum(self) -> tuple[float, float]:
        """(minimum eps_v, eps_a there)."""
        i = int(np.nanargmin(self.eps_v))
        return float(self.eps_v[i]), float(self.eps_a[i])


def direct_curve(path: Path, sigma0: float, label: str = "direct DEM") -> Curve:
    """The direct-DEM reference saved by :func:`cases.direct.save`."""
    import h5py

    with h5py.File(path, "r") as h5:
        F = h5["F"][()]
        cauchy = h5["cauchy"][()]
        eps_a = h5["axial_strain"][()]
        extra = {k: h5.attrs[k] for k in h5.attrs}
    eps_v = np.linalg.det(F) - 1.0
    return Curve(label, eps_a, eps_v, cauchy, sigma0, extra)


def run_mesh(case, run: RunData):
    """The mesh a run was solved on, from its run.h5 (``mesh/`` with its sets): a run folder draws without
    its case's mesh file. A file written before run.h5 held the sets: the case's mesh."""
    if not run.node_sets:
        from cases.build import make_mesh

        return make_mesh(case)
    from fem.mesh import Mesh

    return Mesh(run.nodes, run.elements, run.element_type, dict(run.node_sets), dict(run.edge_sets))


def fem_curve(case, run: RunData, label: str) -> Curve:
    """The macroscopic curve of a FEM x DEM run (``run`` from coupling.runfile.read_run).

    eps_a from the mean platen displacement over H0; eps_v from the current area of the mesh
    (integrated exactly, fem.assembly.Assembler.current_area); the stress is the Gauss-point average
    of the Cauchy stress (the history's mean_cauchy), which for the homogeneous tests is the stress.
    """
    mesh = run_mesh(case, run)
    platen = case.platen()
    comp = 0 if platen.platen == "x" else 1
    nodes = mesh.node_set(platen.set)
    extent = np.ptp(mesh.nodes[:, comp])
    u = run.u
    if u is None:
        raise ValueError("run.h5 holds no /fields/u: cannot compute strains")
    eps_a = -u[:, nodes, comp].mean(axis=1) / extent
    from fem.assembly import Assembler

    asm = Assembler(mesh)
    a0 = asm.reference_area
    eps_v = np.array([asm.current_area(ui) / a0 - 1.0 for ui in u])
    cauchy = run.column("mean_cauchy")  # row 0 is the reference state's initial stress
    if cauchy is None and run.cauchy is not None:
        cauchy = run.cauchy.mean(axis=1)
    if cauchy is None:
        raise ValueError("run.h5 holds neither history/mean_cauchy nor fields/cauchy")
    n = min(len(eps_a), len(cauchy))
    kept = run.column("noise_floor")
    kept = np.zeros(n, dtype=bool) if kept is None else np.asarray(kept[:n], dtype=bool)
    stabilising = run.column("stabilising")  # NaN in the rows of files before it: not stabilised
    stabilising = np.zeros(n) if stabilising is None else np.nan_to_num(np.asarray(stabilising[:n], dtype=float))
    return Curve(label, eps_a[:n], eps_v[:n], cauchy[:n], case.sigma0, kept=kept, stabilising=stabilising)


def deviation(fem: Curve, ref: Curve) -> dict:
    """Relative stress deviation of a FEM x DEM curve from its direct-DEM reference.

    The reference is interpolated (per stress component) at the FEM curve's axial strains; at each
    record the deviation is ||sigma_fem - sigma_ref|| / ||sigma_ref|| (Frobenius norms). Reported:
    the maximum up to the reference's peak of q/p' (all records when the ratio keeps rising), and
    the maximum and the median after it (past the peak one REV rearrangement moves a single record).
    """
    eps = fem.eps_a
    inside = (eps >= ref.eps_a.min() - 1e-12) & (eps <= ref.eps_a.max() + 1e-12)
    sref = np.stack(
        [np.interp(eps, ref.eps_a, ref.cauchy[:, i, j]) for i in range(2) for j in range(2)], axis=-1
    ).reshape(-1, 2, 2)
    rel = np.linalg.norm(fem.cauchy - sref, axis=(1, 2)) / np.linalg.norm(sref, axis=(1, 2))
    ratio = ref.ratio
    i_peak = int(np.nanargmax(ratio))
    rising = i_peak == len(ratio) - 1
    eps_peak = float(ref.eps_a[i_peak])
    before = inside & (eps <= eps_peak + 1e-12)
    after = inside & (eps > eps_peak + 1e-12)
    return {
        "max_before_peak": float(np.max(rel[before])) if before.any() else float("nan"),
        "max_after_peak": float(np.max(rel[after])) if after.any() else float("nan"),
        "median_after_peak": float(np.median(rel[after])) if after.any() else float("nan"),
        "eps_peak": eps_peak,
        "peak_reached": not rising,
        "per_record": rel,
    }


def convergence(run: RunData, tolerance: float) -> dict:
    """How well a run's committed steps balance: the worst true residual (run.h5 ``residual``: a stabilised
    step's without its springs), the number of steps committed above ``tolerance`` (kept at their best
    iterate) and the largest share of a step's work its stabilising springs did (0 without any)."""
    residual = run.column("residual")
    if residual is None or run.n_records < 2:
        return {}
    committed = residual[1:]
    springs, work = run.column("stabilising_work"), run.column("work")
    share = 0.0
    if springs is not None and work is not None and np.nansum(springs[1:]) > 0:
        with np.errstate(divide="ignore", invalid="ignore"):
            share = float(np.nanmax(np.abs(springs[1:]) / np.abs(work[1:])))
    return {
        "worst_residual": float(np.nanmax(committed)),
        "above_tolerance": int(np.sum(committed > tolerance)),
        "stabilising_step_share": share,
    }


def stabilised_steps(run: RunData, work: ndarray | None = None) -> dict:
    """The stabilised steps of a run (fem.NewtonSettings.stabilisation): how many, their largest relative
    stabilising force, and the springs' work as a share of the run's work (sum of |f_int . du| over its
    records: run.h5's ``work``, or ``work`` (n_records,) when given); {} for a run that has none (or a file
    before them)."""
    force, springs = run.column("stabilising"), run.column("stabilising_work")
    total = run.column("work") if work is None else work
    if force is None or not np.nansum(force[1:]) > 0:
        return {}
    return {
        "stabilised": int(np.sum(force[1:] > 0)),
        "stabilising_max": float(np.nanmax(force[1:])),
        "stabilising_work_share": float(np.nansum(springs[1:]) / np.nansum(np.abs(total[1:]))),
    }
