"""The REV handle: prepared reference sample, exact imposed increments of F, states to switch between.

YADE's ``Omega`` is a process-wide singleton with one live scene. A :class:`Rev` holds no scene of its
own: every :meth:`Rev.advance` restores the given :class:`RevState` into the live scene first, applies
the increment, relaxes and saves. Always restoring first makes results bitwise reproducible whatever
happened before in the process (YADE-NOTES, Determinism: restored runs all follow one trajectory, a
never-saved live scene another one, ~1e-14 apart) -- except about once in 1000 runs in a process whose
heap has been churned, when YADE takes an alternative trajectory 1e-10 apart in P
(bench/bench_determinism.py).

Imposing F exactly (YADE-NOTES, "Imposing F through Cell.velGrad"): each step YADE applies
``trsf <- (I + L dt) trsf`` with the velGrad assigned *before the previous* step. For the relative
increment ``dF_rel = F_new F^-1`` over n steps, ``L = (dF_rel^(1/n) - I) / dt`` (principal real
fractional power), and the protocol ``velGrad = L; n steps; velGrad = 0; 1 step`` applies L exactly
n times, so the cell's F equals the target to round-off.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from pathlib import Path

import numpy as np
from scipy.linalg import fractional_matrix_power

from yade_rev import inspection, live, prepare, restore_gate, scene
from yade_rev._finder import omega
from yade_rev.cache import load_cache_entry, save_cache_entry
from yade_rev.engine_base import RevBase
from yade_rev.errors import DeformationError, SpecError, StateError
from yade_rev.relaxation import Relaxation
from yade_rev.relaxation import relax as relax_sample
from yade_rev.spec import QuasiStatic, RevSpec
from yade_rev.state import DeformResult, PreparationReport, RevState

log = logging.getLogger(__name__)

ENV_CACHE = "FEMXDEM_CACHE"


def default_cache_dir() -> Path:
    """``$FEMXDEM_CACHE`` or ``<repo>/.cache/rev``."""
    env = os.environ.get(ENV_CACHE)
    return Path(env) if env else Path(__file__).resolve().parents[1] / ".cache" / "rev"


def first_piola(F: np.ndarray, cauchy: np.ndarray) -> np.ndarray:
    """P = J sigma F^-T."""
    return np.linalg.det(F) * cauchy @ np.linalg.inv(F).T


def _check_tensor(name: str, a: object) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != (2, 2):
        raise DeformationError(f"{name}: expected a (2, 2) array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DeformationError(f"{name} = {arr.tolist()}: expected finite entries")
    return arr


def velocity_gradient(dF_rel: np.ndarray, n: int, dt: float) -> np.ndarray:
    """L such that (I + L dt)^n = dF_rel exactly (to round-off)."""
    root = fractional_matrix_power(dF_rel, 1.0 / n)
    if np.iscomplexobj(root):
        if np.max(np.abs(root.imag)) > 1e-12 * max(1.0, np.max(np.abs(root.real))):
            raise DeformationError(
                f"the relative increment {dF_rel.tolist()} has no real {n}-th root (a rotation of "
                "about pi or more in one increment): expected a smaller increment"
            )
        root = root.real
    return (root - np.eye(2)) / dt


def relax_live(qs: QuasiStatic, step) -> Relaxation:
    """Relax YADE's live scene (velGrad 0) by ``step()`` calls as ``qs`` says (yade_rev.relaxation)."""

    def run(n: int) -> None:
        for _ in range(n):
            step()

    def piola() -> np.ndarray:
        return first_piola(scene.deformation_gradient(), scene.cauchy_stress())

    return relax_sample(qs, run, scene.unbalanced, piola)


class Rev(RevBase):
    """The process-wide handle on YADE's Omega for one REV spec: many states, one live scene.

    ``reference`` (the consolidated sample, F = I, P ~ -sigma0 I) is built on first access, or loaded
    from ``cache_dir`` (keyed by ``spec.key()``, written atomically).
    """

    def __init__(self, spec: RevSpec, cache_dir: Path | str | None = None) -> None:
        if not isinstance(spec, RevSpec):
            raise SpecError(f"spec: expected a RevSpec, got {type(spec).__name__}")
        if spec.engine != "yade":  # a Rev is YADE (e.g. the direct DEM of a native case): yade_rev.make_rev
            spec = dataclasses.replace(spec, engine="yade")
        self.spec = spec
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()

    # -- preparation and cache ---------------------------------------------------------------------
    def _make_reference(self) -> None:
        """Load the prepared reference from the cache, or prepare (and cache) it."""
        cached = load_cache_entry(self.cache_path, self.spec.key())
        if cached is not None:
            try:
                # Once per process: a signed entry whose payload YADE cannot restore would fail every run.
                self.restore(cached[0])
            except StateError as error:
                log.warning("the cached REV %s does not restore (%s): preparing it again", self.cache_path, error)
            else:
                self._reference, self._report = cached
                self._reference_angles = inspection.rotation_angles()  # the live scene is the reference here
                log.info("loaded the prepared REV %s from %s", self.spec.key(), self.cache_path)
                return
        info = prepare.prepare(self.spec)
        state = self.save()
        sigma = state.cauchy
        report = PreparationReport(
            n_discs=self.spec.n_discs,
            porosity=inspection.porosity(),
            void_ratio=inspection.void_ratio(),
            coordination=inspection.coordination_number(),
            rattlers=inspection.rattler_fraction(),
            unbalanced=scene.unbalanced(),
            pressure=float(-0.5 * np.trace(sigma)),
            sigma=sigma,
            isotropy_error=float(np.max(np.abs(sigma + self.spec.sigma0 * np.eye(2)))) / self.spec.sigma0,
            steps=int(info["steps"]),
            wall_time=float(info["wall_time"]),
            timestep=self.spec.timestep,
        )
        save_cache_entry(self.cache_path, self.spec, state, report)
        self._reference, self._report = state, report
        self._reference_angles = inspection.rotation_angles()

    # -- state switching -----------------------------------------------------------------------------
    def restore(self, state: RevState) -> float:
        """Make ``state`` the live scene with this spec's engine list; returns the time it took (s).

        The scene's classes are checked and its engines replaced (:func:`yade_rev.restore_gate.restore_payload`):
        an UnsafeStateError names what a REV state may not hold."""
        if not isinstance(state, RevState):
            raise StateError(f"expected a RevState, got {type(state).__name__}")
        if state.spec_key != self.spec.key():
            raise StateError(
                f"state of spec {state.spec_key!r} cannot be restored into a Rev of spec {self.spec.key()!r}"
            )
        t0 = time.perf_counter()
        live_scenes = live.scenes()
        if live_scenes.switch_to(state):  # still live in a scene of this process: bitwise the restore
            restore_gate.replace_engines(self.spec)
        else:
            live_scenes.claim()
            restore_gate.restore_payload(state.payload, self.spec, source=f"state of spec {state.spec_key}")
            live_scenes.remember(state)
        return time.perf_counter() - t0

    def save(self) -> RevState:
        """Snapshot the live scene (first dropping its potential contacts, which a save leaves out, so that
        the live scene stays bitwise the state: :mod:`yade_rev.live`)."""
        live.drop_potential_contacts()
        O = omega()
        F = scene.deformation_gradient()
        sigma = scene.cauchy_stress()
        state = RevState(
            F=F,
            P=first_piola(F, sigma),
            cauchy=sigma,
            spec_key=self.spec.key(),
            payload=bytes(O.sceneToString()),
            iteration=int(O.iter),
        )
        live.scenes().remember(state)
        return state

    # -- imposed deformation ---------------------------------------------------------------------------
    @restore_gate.no_code()  # no DEM step of a REV runs Python (YADE-NOTES, "Saved states are code")
    def deform(
        self,
        dF: np.ndarray,
        *,
        n_steps: int | None = None,
        quasi_static: QuasiStatic | None = None,
        relax: bool = True,
    ) -> DeformResult:
        """Apply ``F_new = F + dF`` to the live scene (dF w.r.t. the reference), relax, read the stress."""
        t0 = time.perf_counter()
        qs = quasi_static or self.spec.quasi_static
        dF = _check_tensor("dF", dF)
        F_old = scene.deformation_gradient()
        F_new = F_old + dF
        det = float(np.linalg.det(F_new))
        if not det > 0:
            raise DeformationError(
                f"dF = {dF.tolist()} gives F = {F_new.tolist()} with det F = {det:.3e}: expected det F > 0 "
                "(the increment would invert the cell)"
            )
        dF_rel = F_new @ np.linalg.inv(F_old)
        n = qs.n_steps(dF_rel) if n_steps is None else n_steps
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise DeformationError(f"n_steps = {n!r}: expected a positive int")
        n = int(n)
        O = omega()
        live.scenes().changing()
        L = velocity_gradient(dF_rel, n, O.dt)
        step = O.step
        t_step = time.perf_counter()
        scene.set_velgrad(L)
        for _ in range(n):
            step()
        scene.set_velgrad(np.zeros((2, 2)))
        step()
        relaxed = relax_live(qs, step) if relax else None
        step_time = time.perf_counter() - t_step
        # Before the stress is read, so that this run's P is the P of its saved state (and of that state
        # restored) to the last bit: erasing reorders the contacts the stress sums over.
        live.drop_potential_contacts()
        F = scene.deformation_gradient()
        sigma = scene.cauchy_stress()
        return DeformResult(
            F=F,
            cauchy=sigma,
            P=first_piola(F, sigma),
            dem_steps=n + 1,
            relax_steps=relaxed.steps if relaxed else 0,
            unbalanced=relaxed.unbalanced if relaxed else float("nan"),
            stress_noise=relaxed.noise if relaxed else np.zeros((2, 2)),
            wall_time=time.perf_counter() - t0,
            step_time=step_time,
        )

    def _between_windows(self) -> None:
        """A fresh engine list, what a restore of the live scene's save gives it (yade_rev.live), without the
        save (7-8 ms at 400 discs, four times a window of 2 DEM steps; bench/bench_settling.py)."""
        restore_gate.replace_engines(self.spec)

    # -- the live scene --------------------------------------------------------------------------------
    def deformation_gradient(self) -> np.ndarray:
        return scene.deformation_gradient()

    def cauchy_stress(self) -> np.ndarray:
        return scene.cauchy_stress()

    def first_piola(self) -> np.ndarray:
        return first_piola(scene.deformation_gradient(), scene.cauchy_stress())

    def unbalanced(self) -> float:
        return scene.unbalanced()

    def engine_names(self) -> list[str]:
        return scene.engine_names()

    def porosity(self) -> float:
        return inspection.porosity()

    def void_ratio(self) -> float:
        return inspection.void_ratio()

    def coordination_number(self) -> float:
        return inspection.coordination_number()

    def fabric_tensor(self) -> np.ndarray:
        return inspection.fabric_tensor()

    def micro(self) -> np.void:
        """The live scene's micro measures (yade_rev.micro), its rotation from the reference state's
        orientations (NaN until this process made or loaded the reference)."""
        return inspection.micro_measures(self.spec.mu, getattr(self, "_reference_angles", None))

    def contacts(self) -> inspection.Contacts:
        return inspection.contacts()

    def affine_stiffness(self) -> np.ndarray:
        """The live scene's affine contact stiffness S (2, 2, 2, 2); see inspection.affine_stiffness."""
        return inspection.affine_stiffness(self.spec.k_n, self.spec.k_t, self.spec.mu)

    def discs(self) -> tuple[np.ndarray, np.ndarray]:
        return inspection.discs()

    def plot_force_chains(self, path: Path | str, *, periodic_images: bool = True) -> Path:
        return inspection.plot_force_chains(Path(path), periodic_images=periodic_images, sigma0=self.spec.sigma0)
