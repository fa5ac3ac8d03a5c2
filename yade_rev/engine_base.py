"""What every REV engine shares: its prepared reference, and advance as restore, deform and save."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from yade_rev.state import DeformResult, PreparationReport, RevState


class RevBase:
    """What every REV engine shares (yade_rev.Rev, yade_rev.native.NativeRev): its prepared reference sample
    and report, made (or loaded from the cache) on first access by the engine's ``_make_reference`` (it sets
    ``_reference``, ``_report``); ``advance`` and ``run_at_rest`` as the engine's restore, deform and save."""

    _reference: RevState | None = None
    _report: PreparationReport | None = None
    #: The engine's cache file name prefix (``cache_dir / f"{prefix}-{spec key}.state"``).
    CACHE_PREFIX = "rev"

    @property
    def cache_path(self) -> Path:
        """The cache entry of this REV's prepared reference."""
        return self.cache_dir / f"{self.CACHE_PREFIX}-{self.spec.key()}.state"

    def _make_reference(self) -> None:
        raise NotImplementedError

    @property
    def reference(self) -> RevState:
        """The consolidated sample (F = I, P ~ -sigma0 I)."""
        if self._reference is None:
            self._make_reference()
        return self._reference

    @property
    def report(self) -> PreparationReport:
        """How the reference sample was prepared (or that it came from the cache)."""
        if self._report is None:
            self._make_reference()
        return self._report

    def advance(
        self,
        state: RevState,
        dF: np.ndarray,
        *,
        keep_state: bool = True,
        n_steps: int | None = None,
        quasi_static=None,
    ) -> tuple[DeformResult, RevState | None]:
        """Restore ``state``, apply ``F_new = state.F + dF``, relax; the result and the new state (or None).

        Always restoring first gives bitwise reproducible results. ``n_steps`` overrides the quasi-static
        step count (tangent perturbations reuse the main run's n).
        """
        t0 = time.perf_counter()
        restore_time = self.restore(state)
        result = self.deform(dF, n_steps=n_steps, quasi_static=quasi_static)
        new_state, save_time = None, 0.0
        if keep_state:
            t_save = time.perf_counter()
            new_state = self.save()
            save_time = time.perf_counter() - t_save
        result = dataclasses.replace(
            result, wall_time=time.perf_counter() - t0, restore_time=restore_time, save_time=save_time
        )
        return result, new_state

    def run_at_rest(self, n_steps: int, go_on, max_windows: int) -> list[DeformResult]:
        """The live state run on at dF = 0 for windows of ``n_steps`` while ``go_on(the window's DeformResult)``,
        at most ``max_windows``; their results. Between two, the live state becomes what its save and restore make
        (``_between_windows``): bitwise ``advance(keep_state=True)`` window after window (pending.run_on)."""
        results: list[DeformResult] = []
        while len(results) < max_windows:
            if results:
                self._between_windows()
            results.append(self.deform(np.zeros((2, 2)), n_steps=n_steps))
            if not go_on(results[-1]):
                break
        return results

    def _between_windows(self) -> None:  # a save and a restore, unless the engine knows a cheaper way
        self.restore(self.save())
