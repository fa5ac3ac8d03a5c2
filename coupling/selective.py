"""Selective two-scale: the REV of a Gauss point runs only while its state calls for it.

A Gauss point is *active* (its REV runs on every evaluation, as without this module) or *resting*: its
stress is its committed stress plus its last measured tangent applied to its increment, P = P_c + A : dF,
and no REV runs. A resting point's REV state stays where it was committed last (at ``rev_F``); when the
point wakes up, its REV is asked for the whole F accumulated since, F - rev_F, in one run (the REV's own
quasi-static rate sets how many DEM steps that run takes), so the REV always sees its whole deformation
history. The accumulated increment is kept below half the material's max_increment for that reason.

The indicator (per point and step, from what the point does) is the size of its increment against the
increment over which its REV last behaved linearly. Measured on the rough biaxial test (2 x 2 Q8, 100 discs,
to 2 %, every REV active; bench/bench_selective.py measure): the error of the forecast P_c + A : dF grows with
|dF| (log-log correlation 0.73, error ~ 20 |dF|: 92 % of the points within 1 % below |dF| = 2.5e-4, 34 % at
5e-4 to 1e-3, 3 % at 2e-3 to 4e-3), while whether the point loads or unloads (its stress ratio q/p against
the largest it reached) does not separate them (48 % against 44 % within 1 %). So:

- an active point goes to rest after a committed step whose forecast was linear: its committed P is within
  half the ``tolerance`` x |P| of its start-of-step P plus its last tangent of the step before applied to
  the step's increment (the prediction it would have made resting);
- its reach is the step's increment times tolerance / (the forecast's error), between 1 and ``growth``: the
  increment at which, the error growing with |dF|, the forecast would reach the tolerance; every passed
  verification enlarges it the same way from the increment the REV was verified over;
- a resting point wakes up (in the middle of a step too: the REV answers for it from that evaluation on)
  when the F accumulated since its REV last ran exceeds its reach, or turns by more than 60 degrees from the
  increment it was linear along (MIN_COSINE: unloading after loading, where the tangent changes).

Error control: every step a rotating sample of the resting points (``verify_fraction`` of them) runs its
REV in the same worker pass as the active points, and its answer is compared with its prediction. A
verified point off by more than ``tolerance`` wakes up with its neighbours (the points of every element
sharing a node with its own) and the material evaluates that iterate again at once with them awake (the
points that ran already answer from their workers' trials, no run), so no prediction found wrong reaches
the solver's equilibrium: the iterate is redone, not the whole step (a step cut, measured on the rough
biaxial 2 x 2 quick test, turned 12 failed checks into 9 more steps and 50 % more REV runs).

Everything a step leaves is in ``memory()`` (a checkpoint's ``material`` arrays, prefixed ``selective_``), so
a resumed run continues bitwise, resting points included.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from coupling.errors import CouplingSettingsError

log = logging.getLogger(__name__)

PREFIX = "selective_"
#: A resting point wakes when its accumulated increment turns from the direction it was linear along by more
#: than 60 degrees: measured on one 64-disc REV, a tangent verified on a loading increment predicted the
#: unloading that followed 7 % off (well within its reach in size).
MIN_COSINE = 0.5


@dataclass(frozen=True)
class SelectiveSettings:
    """How the selective two-scale decides and checks.

    tolerance: the relative stress error (|P - P_predicted| / |P|, Frobenius) a prediction may have;
    verify_fraction: the share of the resting points verified by a real REV run each step (at least one);
    growth: how far beyond the increment a point was seen to respond linearly over it may rest, at most;
    neighbours: for each Gauss point, the points woken with it (the mesh's elements sharing a node with its
    own; None: itself only).
    """

    enabled: bool = False
    tolerance: float = 0.02
    verify_fraction: float = 0.25
    growth: float = 4.0
    neighbours: tuple[tuple[int, ...], ...] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise CouplingSettingsError(f"selective enabled = {self.enabled!r}: expected true or false")
        if not (isinstance(self.tolerance, int | float) and 0 < self.tolerance < 1):
            raise CouplingSettingsError(f"selective tolerance = {self.tolerance!r}: expected a number in (0, 1)")
        if not (isinstance(self.verify_fraction, int | float) and 0 < self.verify_fraction <= 1):
            raise CouplingSettingsError(
                f"selective verify_fraction = {self.verify_fraction!r}: expected a number in (0, 1]"
            )
        if not (isinstance(self.growth, int | float) and self.growth >= 1):
            raise CouplingSettingsError(f"selective growth = {self.growth!r}: expected a number >= 1")


def neighbours_of(elements: np.ndarray, points_per_element: int) -> tuple[tuple[int, ...], ...]:
    """For each Gauss point (element-major numbering, ``points_per_element`` each), the points of every
    element sharing a node with its element (its own included). elements: (n_elements, n_nodes_each)."""
    elements = np.asarray(elements)
    n_elements = len(elements)
    incidence = np.zeros((n_elements, int(elements.max()) + 1), dtype=bool)
    incidence[np.arange(n_elements)[:, None], elements] = True
    touching = (incidence.astype(np.int64) @ incidence.T.astype(np.int64)) > 0  # (n_elements, n_elements)
    per_element = [
        tuple(int(e * points_per_element + q) for e in np.flatnonzero(row) for q in range(points_per_element))
        for row in touching
    ]
    return tuple(per_element[g // points_per_element] for g in range(n_elements * points_per_element))


def stress_ratio(P: np.ndarray) -> np.ndarray:
    """The mobilised ratio q / p (n,) of stresses P (n, 2, 2): q the radius of the symmetric part's Mohr
    circle, p its mean (compression negative in the REV, so |p|)."""
    sym = 0.5 * (P + np.swapaxes(P, -1, -2))
    p = 0.5 * np.abs(sym[:, 0, 0] + sym[:, 1, 1])
    q = np.sqrt((0.5 * (sym[:, 0, 0] - sym[:, 1, 1])) ** 2 + sym[:, 0, 1] ** 2)
    return q / np.maximum(p, 1e-300)


def relative_error(P: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """|P - predicted| / |P| (n,) in the Frobenius norm (P, predicted: (n, 2, 2))."""
    scale = np.maximum(np.linalg.norm(P.reshape(len(P), -1), axis=1), 1e-300)
    return np.linalg.norm((P - predicted).reshape(len(P), -1), axis=1) / scale


def _unit(dF: np.ndarray) -> np.ndarray:
    """dF (n, 2, 2) over its Frobenius norm (zero where it is zero)."""
    norm = np.linalg.norm(dF.reshape(len(dF), -1), axis=1)[:, None, None]
    return np.where(norm > 0, dF / np.maximum(norm, 1e-300), 0.0)


def apply(A: np.ndarray, dF: np.ndarray) -> np.ndarray:
    """A : dF (n, 2, 2) for tangents A (n, 2, 2, 2, 2) and increments dF (n, 2, 2)."""
    return np.einsum("giJkL,gkL->giJ", A, dF)


class Selective:
    """The active/resting state of every Gauss point and the step's plan (see the module docstring).

    n_gauss_points: the points; settings: a SelectiveSettings; max_increment: the material's largest |dF|
    entry of one REV run; memory: a checkpoint's ``selective_`` arrays (``memory()``), empty for a new run.
    """

    def __init__(self, n_gauss_points: int, settings: SelectiveSettings, max_increment: float, memory: dict):
        n = self.n_gauss_points = int(n_gauss_points)
        self.settings = settings
        self.max_reach = 0.5 * float(max_increment)
        if settings.neighbours is not None and len(settings.neighbours) != n:
            raise CouplingSettingsError(f"selective neighbours for {len(settings.neighbours)} points, expected {n}")
        get = {name[len(PREFIX) :]: value for name, value in memory.items() if name.startswith(PREFIX)}
        self.active = np.array(get.get("active", np.ones(n)), dtype=bool)
        self.committed_P = np.array(get.get("committed_P", np.zeros((n, 2, 2))), dtype=float)
        self.tangent = np.array(get.get("tangent", np.zeros((n, 2, 2, 2, 2))), dtype=float)
        self.has_tangent = np.array(get.get("has_tangent", np.zeros(n)), dtype=bool)
        self.rev_F = np.array(get.get("rev_F", np.tile(np.eye(2), (n, 1, 1))), dtype=float)
        self.reach = np.array(get.get("reach", np.zeros(n)), dtype=float)
        self.direction = np.array(get.get("direction", np.zeros((n, 2, 2))), dtype=float)
        self.sample = np.array(get.get("sample", np.zeros(n)), dtype=bool)
        self.rotation = int(get.get("rotation", 0))
        self.redone = 0  # evaluations made again because a verification woke points up
        self._new_step()
        # What the last committed step did (run.h5's history and fields).
        self.last = {"active": int(n), "verified": 0, "verify_error": 0.0, "ran": np.ones(n)}

    def _new_step(self) -> None:
        self.woken = np.zeros(self.n_gauss_points, dtype=bool)  # woken within this step (kept across a redo)
        self._ran = np.zeros(self.n_gauss_points, dtype=bool)
        self._errors = np.zeros(self.n_gauss_points)
        self._trial_tangent: np.ndarray | None = None
        self._trial_has = np.zeros(self.n_gauss_points, dtype=bool)

    # -- one evaluation ------------------------------------------------------------------------
    def plan(self, F: np.ndarray, committed_F: np.ndarray) -> np.ndarray:
        """The points whose REV runs at F (n_gp, 2, 2): the active ones, this step's sample, and every resting
        point the indicator wakes up now (its accumulated F beyond its reach). Returns the mask (n_gp,)."""
        resting = ~(self.active | self.woken)
        moved = (F - self.rev_F).reshape(self.n_gauss_points, -1)
        accumulated = np.abs(moved).max(axis=1)
        along = np.einsum("gk,gk->g", moved, self.direction.reshape(self.n_gauss_points, -1))
        turned = along < MIN_COSINE * np.linalg.norm(moved, axis=1)  # a reversal: unloading after loading
        wake = resting & ((accumulated > np.minimum(self.reach, self.max_reach)) | turned)
        self.woken |= wake
        run = self.active | self.woken | self.sample
        self._ran |= run
        return run

    def predict(self, F: np.ndarray, committed_F: np.ndarray) -> np.ndarray:
        """The resting prediction P_c + A : (F - F_c) (n_gp, 2, 2) of every point."""
        return self.committed_P + apply(self.tangent, F - committed_F)

    def rev_increments(self, F: np.ndarray, run: np.ndarray, grid) -> np.ndarray:
        """The increments (n_gp, 2, 2) the REVs are asked for: F - rev_F on the material's grid (``grid``,
        a function of increments) where the REV runs, zero elsewhere (its state stays as committed)."""
        increments = grid(np.where(run[:, None, None], F - self.rev_F, 0.0))
        return np.where(run[:, None, None], increments, 0.0) + 0.0

    def answer(self, F, committed_F, P, run, measures, noise):
        """The material's P (n_gp, 2, 2), micro measures (n_gp,) and stress noise (n_gp, 2, 2): the REVs' where
        they ran (P's, ``measures[0]``'s and noise's rows), elsewhere the prediction, the committed measures
        (``measures[1]``) and no noise. The sample's REV answers are compared with their predictions: when
        one is off by more than the tolerance, it and its neighbours are woken and None is returned (the
        material evaluates the iterate again with them, so no wrong prediction reaches the solver)."""
        predicted = self.predict(F, committed_F)
        checked = self.sample & run & ~(self.active | self.woken) & self.has_tangent
        errors = np.where(checked, relative_error(P, predicted), 0.0)
        self._errors = np.maximum(self._errors, errors)
        wrong = np.flatnonzero(errors > self.settings.tolerance)
        if len(wrong):
            for g in wrong:
                self.woken[list(self.neighbours(int(g)))] = True
            self.redone += 1
            log.info(
                "resting Gauss point %d predicted %.3g off its REV (tolerance %g): %d point(s) woken, the iterate "
                "evaluated again", int(wrong[0]), errors[wrong].max(), self.settings.tolerance, int(self.woken.sum()),
            )  # fmt: skip
            return None
        measured = np.where(run, measures[0], measures[1])
        return np.where(run[:, None, None], P, predicted), measured, np.where(run[:, None, None], noise, 0.0)

    def neighbours(self, g: int) -> tuple[int, ...]:
        """The points woken with ``g`` (its own element's and its neighbours')."""
        return (g,) if self.settings.neighbours is None else self.settings.neighbours[g]

    def answer_tangent(self, A: np.ndarray, run: np.ndarray) -> np.ndarray:
        """The material's A (n_gp, 2, 2, 2, 2): the strategy's where the REV ran (remembered as the point's
        last measured tangent at the next commit), the resting tangent elsewhere."""
        self._trial_tangent = np.where(run[:, None, None, None, None], A, self._trial_tangent_or_held())
        self._trial_has |= run
        resting = ~run & self.has_tangent
        return np.where(resting[:, None, None, None, None], self.tangent, A)

    def _trial_tangent_or_held(self) -> np.ndarray:
        return self.tangent if self._trial_tangent is None else self._trial_tangent

    # -- step control ---------------------------------------------------------------------------
    def commit(self, F: np.ndarray, committed_F: np.ndarray, P: np.ndarray) -> None:
        """The step's trial at F (n_gp, 2, 2) with the material's P (n_gp, 2, 2) is committed (committed_F:
        the F before it). Each point whose REV ran moves its rev_F; the indicator puts points to rest; the
        next step's sample is drawn."""
        ran = self._ran
        step_increment = F - committed_F
        start_P = self.committed_P
        tangent = np.where(self._trial_has[:, None, None, None, None], self._trial_tangent_or_held(), self.tangent)
        # The forecast the point's tangent of the step before made (the one it would have rested with), not
        # this step's: a secant tangent is updated within the step to map the step's own increment exactly.
        linear_error = relative_error(P, start_P + apply(self.tangent, step_increment))
        size = np.abs(step_increment).reshape(self.n_gauss_points, -1).max(axis=1)
        awake = self.active | self.woken
        tolerance = self.settings.tolerance
        to_rest = awake & ran & self._trial_has & self.has_tangent & (linear_error <= 0.5 * tolerance) & (size > 0)
        verified_ok = self.sample & ran & ~awake & self.has_tangent
        accumulated = np.abs(F - self.rev_F).reshape(self.n_gauss_points, -1).max(axis=1)
        self.reach = np.where(to_rest, size * self._scale(linear_error), self.reach)
        verified_reach = accumulated * self._scale(self._errors)
        self.reach = np.where(verified_ok, np.maximum(self.reach, verified_reach), self.reach)
        self.direction = np.where(to_rest[:, None, None], _unit(step_increment), self.direction)
        self.direction = np.where(verified_ok[:, None, None], _unit(F - self.rev_F), self.direction)
        self.tangent = tangent
        self.has_tangent = self.has_tangent | self._trial_has
        self.committed_P = np.array(P, dtype=float)
        self.rev_F = np.where(ran[:, None, None], F, self.rev_F)
        verified = self.sample & ~self.active  # resting when the step started, woken by its check or not
        self.active = awake & ~to_rest
        self.last = {
            "active": int(awake.sum()),
            "verified": int(verified.sum()),
            "verify_error": float(self._errors[verified].max()) if verified.any() else 0.0,
            "ran": ran.astype(float),
        }
        self._draw_sample()
        self._new_step()

    def _scale(self, errors: np.ndarray) -> np.ndarray:
        """How far beyond an increment forecast with ``errors`` (n_gp,) the error would reach the tolerance, the
        error growing in proportion to |dF|: tolerance / error, between 1 and growth."""
        tolerance = self.settings.tolerance
        return np.clip(tolerance / np.maximum(errors, tolerance / self.settings.growth), 1.0, self.settings.growth)

    def _draw_sample(self) -> None:
        """The next step's verified points: every k-th resting point, k = 1 / verify_fraction, by rotation."""
        resting = np.flatnonzero(~self.active)
        self.sample = np.zeros(self.n_gauss_points, dtype=bool)
        if not len(resting):
            return
        every = max(1, round(1.0 / self.settings.verify_fraction))
        self.sample[resting[self.rotation % every :: every]] = True
        if not self.sample.any():
            self.sample[resting[self.rotation % len(resting)]] = True
        self.rotation += 1

    def revert(self) -> None:
        """A failed attempt: its trials are forgotten; the points woken in it stay awake for the retry."""
        woken = self.woken
        self._new_step()
        self.woken = woken

    def memory(self) -> dict[str, np.ndarray]:
        """The committed selective state as named arrays (a checkpoint's, prefixed ``selective_``)."""
        arrays = {
            "active": self.active,
            "committed_P": self.committed_P,
            "tangent": self.tangent,
            "has_tangent": self.has_tangent,
            "rev_F": self.rev_F,
            "reach": self.reach,
            "direction": self.direction,
            "sample": self.sample,
            "rotation": np.array(self.rotation),
        }
        return {PREFIX + name: np.array(value) for name, value in arrays.items()}

    def record(self) -> tuple[dict, dict]:
        """The last committed step for run.h5: history columns (active, verified points and their largest
        relative error) and the Gauss-point field ``active`` (n_gp,) (1 where the REV ran)."""
        row = {
            "active_points": self.last["active"],
            "verified_points": self.last["verified"],
            "verify_error": self.last["verify_error"],
        }
        return row, {"active": np.asarray(self.last["ran"], dtype=float)}
