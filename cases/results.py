"""Macroscopic curves of a run, in soil-mechanics convention, from run.h5 and direct.h5.

Code keeps tension positive; curves use compression positive (DESIGN.md, Conventions):
p' = -(s1 + s2) / 2, q = |s1 - s2| (s1, s2 principal Cauchy stresses), eps_a = -(H - H0) / H0,
eps_v = (A - A0) / A0 (dilation positive), stresses divided by sigma0 where a plot asks for it.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy import ndarray

from cases.mechanics import principal

logger = logging.getLogger(__name__)


@dataclass
class Curve:
    """One loading path. Arrays are per record (record 0 is the consolidated reference state).

    Attributes:
        eps_a: (n,) axial strain, compression positive.
        eps_v: (n,) volumetric strain (A - A0) / A0, dilation positive.
        cauchy: (n, 2, 2) macroscopic Cauchy stress, tension positive.
    """

    label: str
    eps_a: ndarray
    eps_v: ndarray
    cauchy: ndarray
    sigma0: float
    extra: dict = field(default_factory=dict)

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


@dataclass
class RunData:
    """What plotting needs from a run folder's run.h5 (FEM x DEM)."""

    config: dict
    history: dict[str, ndarray]
    u: ndarray | None
    F: ndarray | None
    cauchy: ndarray | None
    void_ratio: ndarray | None
    attrs: dict


def read_run(path: Path) -> RunData:
    """Read run.h5 (written by coupling.run_two_scale; layout in coupling/run.py)."""
    import h5py

    with h5py.File(path, "r") as h5:
        raw = h5.attrs.get("config", "{}")
        config = json.loads(raw if isinstance(raw, str) else raw.decode())
        history: dict[str, ndarray] = {}
        if "history" in h5:
            for name, obj in h5["history"].items():
                if isinstance(obj, h5py.Dataset):
                    history[name] = obj[()]
            if "boundary_forces" in h5["history"]:
                for name, obj in h5["history/boundary_forces"].items():
                    history[f"boundary_forces/{name}"] = obj[()]
        fields = h5.get("fields")

        def get(name):
            return fields[name][()] if fields is not None and name in fields else None

        attrs = {k: h5.attrs[k] for k in h5.attrs if k != "config"}
        return RunData(config, history, get("u"), get("F"), get("cauchy"), get("void_ratio"), attrs)


def fem_curve(case, run: RunData, label: str) -> Curve:
    """The macroscopic curve of a FEM x DEM run.

    eps_a from the mean platen displacement over H0; eps_v from the current area of the mesh
    (integrated exactly, fem.assembly.Assembler.current_area); the stress is the Gauss-point average
    of the Cauchy stress (the history's mean_cauchy), which for the homogeneous tests is the stress.
    """
    from cases.build import make_mesh

    mesh = make_mesh(case)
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
    cauchy = _history_get(run.history, "mean_cauchy")
    if cauchy is None and run.cauchy is not None:
        cauchy = run.cauchy.mean(axis=1)
    if cauchy is None:
        raise ValueError("run.h5 holds neither history/mean_cauchy nor fields/cauchy")
    cauchy = np.asarray(cauchy)
    if len(cauchy) == len(eps_a) - 1:  # history per converged step: prepend the reference state
        cauchy = np.concatenate([-case.sigma0 * np.eye(2)[None], cauchy])
    cauchy = cauchy.copy()
    if not np.all(np.isfinite(cauchy[0])):  # row 0 is the prestressed reference state
        cauchy[0] = -case.sigma0 * np.eye(2)
    n = min(len(eps_a), len(cauchy))
    return Curve(label, eps_a[:n], eps_v[:n], cauchy[:n], case.sigma0)


def _history_get(history: dict, name: str):
    for key, value in history.items():
        if key.split("/")[-1] == name:
            return value
    return None


def history_value(history: dict, name: str):
    return _history_get(history, name)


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
