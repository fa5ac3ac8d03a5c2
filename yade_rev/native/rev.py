"""The native DEM behind the REV interface of :class:`yade_rev.Rev` (``RevSpec.engine = "native"``).

Same spec, same increments, same protocol: an increment ``dF_rel = F_new F^-1`` is imposed over n REV
steps (``SUBSTEPS`` native steps of ``spec.timestep / SUBSTEPS`` each) at the constant L with
``(I + L dt)^(n SUBSTEPS) = dF_rel`` (the native cell applies L in the step it is given: no deferral to
compensate), one REV step at L = 0 (counted in ``dem_steps`` = n + 1, as YADE's), then the relaxation
to ``relax_tolerance`` of the same unbalanced-force ratio. States are :class:`yade_rev.RevState` whose
payload is a native :class:`Sample` (``Sample.to_bytes``).

The reference sample is not prepared here: ``reference_source(spec)`` returns it as a :class:`Sample`
(``yade_rev.make_rev`` imports YADE's prepared sample, so both engines start from the same discs); it
is cached in ``cache_dir`` under the native spec's key, so later runs need no YADE at all.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.linalg import fractional_matrix_power

from yade_rev.cache import load_cache_entry, save_cache_entry
from yade_rev.engine_base import RevBase
from yade_rev.errors import DeformationError, StateError
from yade_rev.micro import measures
from yade_rev.native.engine import ContactModel, NativeDem
from yade_rev.native.sample import Sample
from yade_rev.relaxation import Relaxation
from yade_rev.relaxation import relax as relax_sample
from yade_rev.spec import QuasiStatic, RevSpec
from yade_rev.state import DeformResult, PreparationReport, RevState

log = logging.getLogger(__name__)

#: Neighbour-list skin as a fraction of the largest radius (quasi-static runs rebuild rarely with it).
SKIN = 0.2
#: Native steps per REV step. Gear's predictor-corrector takes the viscous force from its predicted
#: velocities, and critically damped contacts (beta = 1) limit its step: at YADE's dt a 100-disc sample
#: blew up within 300 steps, at dt / 2 a 64-disc one still grew slowly under loading (unbalanced 1e-2
#: after relaxing, 2 in a FEM run), at dt / 4 both relax to 4e-5 (a scan of dt and beta on YADE's prepared
#: samples). Step counts of the REV interface (n_steps, relaxation) stay in
#: REV steps of ``spec.timestep``: the same physical time as YADE's.
SUBSTEPS = 4


def contact_model(spec: RevSpec, *, coulomb: str = "elastic") -> ContactModel:
    """The native contact law and numerics of ``spec`` (dt = spec.timestep / SUBSTEPS)."""
    return ContactModel(
        k_n=spec.k_n,
        k_t=spec.k_t,
        mu=spec.mu,
        damping_ratio=spec.damping_ratio if "normal_damping" in spec.effects else 0.0,
        dt=spec.timestep / SUBSTEPS,
        skin=SKIN * spec.radius_range[1],
        coulomb=coulomb,
    )


def first_piola(F: np.ndarray, cauchy: np.ndarray) -> np.ndarray:
    """P = J sigma F^-T."""
    return np.linalg.det(F) * cauchy @ np.linalg.inv(F).T


def velocity_gradient(dF_rel: np.ndarray, n: int, dt: float) -> np.ndarray:
    """L with (I + L dt)^n = dF_rel (principal real root)."""
    root = fractional_matrix_power(dF_rel, 1.0 / n)
    if np.iscomplexobj(root):
        if np.max(np.abs(root.imag)) > 1e-12 * max(1.0, np.max(np.abs(root.real))):
            raise DeformationError(
                f"the relative increment {dF_rel.tolist()} has no real {n}-th root: expected a smaller one"
            )
        root = root.real
    return (root - np.eye(2)) / dt


class NativeRev(RevBase):
    """One REV spec on the native DEM: many states, one live :class:`NativeDem`."""

    CACHE_PREFIX = "native"

    def __init__(
        self,
        spec: RevSpec,
        cache_dir: Path | str,
        reference_source: Callable[[RevSpec], Sample] | None = None,
        *,
        coulomb: str = "elastic",
    ) -> None:
        if not isinstance(spec, RevSpec) or spec.engine != "native":
            raise TypeError(f"spec: expected a RevSpec with engine 'native', got {spec!r}")
        self.spec = spec
        self.cache_dir = Path(cache_dir)
        self.model = contact_model(spec, coulomb=coulomb)
        self._source = reference_source
        self.dem: NativeDem | None = None

    # -- the reference ------------------------------------------------------------------------------
    def _make_reference(self) -> None:
        """Load the native reference from the cache, or import YADE's sample of the spec (and cache it)."""
        cached = load_cache_entry(self.cache_path, self.spec.key())
        if cached is not None:
            self._reference, self._report = cached
            return
        if self._source is None:
            raise StateError(f"no cached native reference at {self.cache_path} and no reference_source to import one")
        t0 = time.perf_counter()
        sample = self._source(self.spec)
        self._set_live(sample)
        state = self.save()
        sigma = state.cauchy
        report = PreparationReport(
            n_discs=sample.n,
            porosity=self.porosity(),
            void_ratio=self.void_ratio(),
            coordination=self.coordination_number(),
            rattlers=float(np.mean(self._contacts_per_disc() < 2)),
            unbalanced=self.unbalanced(),
            pressure=float(-0.5 * np.trace(sigma)),
            sigma=sigma,
            isotropy_error=float(np.max(np.abs(sigma + self.spec.sigma0 * np.eye(2)))) / self.spec.sigma0,
            steps=0,
            wall_time=time.perf_counter() - t0,
            timestep=self.spec.timestep,
        )
        save_cache_entry(self.cache_path, self.spec, state, report)
        self._reference, self._report = state, report

    # -- states ----------------------------------------------------------------------------------------
    def _set_live(self, sample: Sample) -> None:
        self.dem = NativeDem(sample, self.model, track_energy=False)

    def _live(self) -> NativeDem:
        if self.dem is None:
            self.restore(self.reference)
        return self.dem

    def restore(self, state: RevState) -> float:
        """Make ``state`` the live sample; returns the time it took (s)."""
        if not isinstance(state, RevState):
            raise StateError(f"expected a RevState, got {type(state).__name__}")
        if state.spec_key != self.spec.key():
            raise StateError(
                f"state of spec {state.spec_key!r} cannot be restored into a NativeRev of {self.spec.key()!r}"
            )
        t0 = time.perf_counter()
        self._set_live(Sample.from_bytes(state.payload))
        return time.perf_counter() - t0

    def save(self) -> RevState:
        dem = self._live()
        F, sigma = dem.F.copy(), dem.stress()
        return RevState(
            F=F,
            P=first_piola(F, sigma),
            cauchy=sigma,
            spec_key=self.spec.key(),
            payload=dem.sample().to_bytes(),
            iteration=dem.iteration,
        )

    def sample(self) -> Sample:
        """The live state as plain arrays (for ``yade_rev.export.scene_from_sample`` and pictures)."""
        return self._live().sample()

    # -- imposed deformation ------------------------------------------------------------------------
    def deform(
        self,
        dF: np.ndarray,
        *,
        n_steps: int | None = None,
        quasi_static: QuasiStatic | None = None,
        relax: bool = True,
    ) -> DeformResult:
        """Apply ``F_new = F + dF`` to the live sample (dF w.r.t. the reference), relax, read the stress."""
        t0 = time.perf_counter()
        qs = quasi_static or self.spec.quasi_static
        dem = self._live()
        dF = np.asarray(dF, dtype=float)
        if dF.shape != (2, 2) or not np.all(np.isfinite(dF)):
            raise DeformationError(f"dF = {dF.tolist()}: expected a finite (2, 2) array")
        F_new = dem.F + dF
        if not np.linalg.det(F_new) > 0:
            raise DeformationError(f"dF = {dF.tolist()} gives det F = {np.linalg.det(F_new):.3e}: expected det F > 0")
        dF_rel = F_new @ np.linalg.inv(dem.F)
        n = qs.n_steps(dF_rel) if n_steps is None else n_steps
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise DeformationError(f"n_steps = {n!r}: expected a positive int")
        L = velocity_gradient(dF_rel, int(n) * SUBSTEPS, self.model.dt)
        zero = np.zeros((2, 2))
        for _ in range(int(n) * SUBSTEPS):
            dem.step(L)
        for _ in range(SUBSTEPS):
            dem.step(zero)
        relaxed = self._relax(dem, qs) if relax else None
        sigma = dem.stress()
        wall = time.perf_counter() - t0
        return DeformResult(
            F=dem.F.copy(),
            cauchy=sigma,
            P=first_piola(dem.F, sigma),
            dem_steps=int(n) + 1,
            relax_steps=relaxed.steps if relaxed else 0,
            unbalanced=relaxed.unbalanced if relaxed else float("nan"),
            stress_noise=relaxed.noise if relaxed else np.zeros((2, 2)),
            wall_time=wall,
            step_time=wall,
        )

    @staticmethod
    def _relax(dem, qs: QuasiStatic) -> Relaxation:
        """Relax the live sample as ``qs`` says (yade_rev.relaxation), SUBSTEPS native steps per REV step."""
        zero = np.zeros((2, 2))

        def run(n: int) -> None:
            for _ in range(n * SUBSTEPS):
                dem.step(zero)

        def piola() -> np.ndarray:
            return first_piola(dem.F, dem.stress())

        return relax_sample(qs, run, dem.unbalanced, piola, engine="native ")

    # -- the live sample -----------------------------------------------------------------------------
    def deformation_gradient(self) -> np.ndarray:
        return self._live().F.copy()

    def cauchy_stress(self) -> np.ndarray:
        return self._live().stress()

    def first_piola(self) -> np.ndarray:
        return first_piola(self.deformation_gradient(), self.cauchy_stress())

    def unbalanced(self) -> float:
        return self._live().unbalanced()

    def engine_names(self) -> list[str]:
        return ["NativeDem", f"Gear3 dt=timestep/{SUBSTEPS}", f"coulomb={self.model.coulomb}"]

    def porosity(self) -> float:
        dem = self._live()
        return 1.0 - float(np.sum(math.pi * dem.radius**2)) / dem.area

    def void_ratio(self) -> float:
        phi = self.porosity()
        return phi / (1.0 - phi)

    def _contacts_per_disc(self) -> np.ndarray:
        dem = self._live()
        c = dem.forces
        loaded = c.touching & (np.linalg.norm(c.vector, axis=1) > 0)
        return np.bincount(dem.i[loaded], minlength=len(dem.radius)) + np.bincount(
            dem.j[loaded], minlength=len(dem.radius)
        )

    def coordination_number(self) -> float:
        """2 N_c / N over force-carrying contacts."""
        counts = self._contacts_per_disc()
        return float(np.sum(counts)) / len(counts)

    def fabric_tensor(self) -> np.ndarray:
        c = self._live().forces
        n = c.n[c.touching]
        return np.einsum("ci,cj->ij", n, n) / max(len(n), 1)

    def micro(self) -> np.void:
        """The live sample's micro measures (yade_rev.micro), as ``yade_rev.Rev.micro``; its rotation is the
        discs' accumulated angle since the reference (not wrapped to a half turn: the native sample keeps it), NaN
        until this process made or loaded the reference."""
        theta0 = getattr(self, "_reference_theta", None)
        if theta0 is None and self._reference is not None:  # NaN until made or loaded: no import of it here
            theta0 = self._reference_theta = Sample.from_bytes(self._reference.payload).theta
        dem = self._live()
        c = dem.forces
        t = c.touching
        return measures(
            void_ratio=self.void_ratio(),
            n_discs=len(dem.radius),
            normal=c.n[t],
            force=c.vector[t],
            normal_force=c.fn[t],
            shear_force=np.abs(c.ft[t]),
            mu=self.model.mu,
            rotation=np.nan if theta0 is None else float(np.mean(dem.theta - theta0)),
        )

    def affine_stiffness(self) -> np.ndarray:
        """Affine contact stiffness S (2, 2, 2, 2), as ``yade_rev.inspection.affine_stiffness``."""
        dem = self._live()
        c = dem.forces
        n, d = c.n[c.touching], c.d[c.touching]
        sticking = np.abs(c.ft[c.touching]) < self.model.mu * np.maximum(c.fn[c.touching], 0.0) * (1.0 - 1e-9)
        nn = np.einsum("ci,ck->cik", n, n)
        spring = self.model.k_n * nn + np.where(sticking, self.model.k_t, 0.0)[:, None, None] * (np.eye(2) - nn)
        return np.einsum("cik,cj,cl->ijkl", spring, d, d) / dem.area

    def discs(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (n, 2) wrapped into the cell, radii (n,)."""
        dem = self._live()
        s = dem.x @ np.linalg.inv(dem.h).T
        return (s - np.floor(s)) @ dem.h.T, dem.radius.copy()
