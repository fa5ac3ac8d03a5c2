"""DemMaterial: one YADE REV per Gauss point, seen by fem as a Material.

``evaluate(F)`` sends each Gauss point its increment dF = F - F_committed; the worker owning the
point restores its committed state, applies dF quasi-statically, relaxes and returns P; with a
tangent it also runs the strategy's perturbed increments from the committed state (paper eq. 6).
``commit`` makes the last evaluated trials the committed states; ``revert`` drops them.
"""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from coupling import tangent as tangents
from coupling.arguments import check_n_gauss_points, checked_seeds
from coupling.errors import CallOrderError, CouplingSettingsError, WorkerError
from coupling.held_tangent import HeldTangent
from coupling.identity import SNAP_TOLERANCE, StateIdentity
from coupling.pools import Pool, make_pool, points_by_worker
from coupling.protocol import CallStats, Evaluate, MaterialStats, Setup
from coupling.recovery import Recovery
from coupling.selective import Selective
from coupling.settings import DemSettings
from fem.errors import MaterialFailure
from yade_rev import limit_blas_threads, micro

log = logging.getLogger(__name__)


class DemMaterial:
    """The DEM constitutive module (a ``fem`` Material): one REV state per Gauss point.

    spec: a ``yade_rev.RevSpec``; n_gauss_points: number of points (element-major, as fem numbers them);
    settings: how stresses and tangents are measured (coupling.settings.DemSettings; None: its defaults).
    The rest are resources and restored state: pool: "process", "inprocess", "mpi", or a ready Pool, of
    ``workers`` workers running ``threads`` threads each; seeds: one REV seed per Gauss point for a
    heterogeneous field (default: all points start from the spec's sample); cache_dir: the REV sample cache.
    A resume gives a checkpoint's ``states`` (state key per point, bytes per key), ``committed_F`` (the FEM's
    F at the checkpoint) and ``tangent_memory`` (its ``material`` arrays, ``tangent_memory()``), to continue
    bitwise; trust_states: accept checkpoint states not signed by this user's key (--trust-states); yade_rev's
    scene checks apply whatever it says.
    """

    def __init__(
        self,
        spec,
        n_gauss_points: int,
        settings: DemSettings | None = None,
        *,
        pool: str | Pool = "process",
        workers: int | None = None,
        seeds: list[int] | np.ndarray | None = None,
        cache_dir=None,
        threads: int = 1,
        states: tuple[dict[int, str], dict[str, bytes]] | None = None,
        committed_F: np.ndarray | None = None,
        trust_states: bool = False,
        tangent_memory: dict[str, np.ndarray] | None = None,
    ):
        settings = DemSettings() if settings is None else settings
        if not isinstance(settings, DemSettings):
            raise CouplingSettingsError(f"settings must be a coupling.DemSettings or None, got {settings!r}")
        self.settings = settings
        self.strategy = settings.tangent
        self.delta = settings.perturbation
        self.n_gauss_points = check_n_gauss_points(n_gauss_points)
        # The FEM's small batched linear algebra and the workers' (which inherit it): one BLAS thread.
        limit_blas_threads()
        self.spec = spec
        self.seeds = seeds = checked_seeds(seeds, self.n_gauss_points)
        self.pool: Pool = make_pool(pool, workers, threads) if isinstance(pool, str) else pool
        self._points = points_by_worker(self.n_gauss_points, self.pool.n_workers)
        self.committed_F = np.tile(np.eye(2), (self.n_gauss_points, 1, 1))
        if committed_F is not None:
            self.committed_F = np.array(committed_F, dtype=float).reshape(self.n_gauss_points, 2, 2)
        self._no_trial()
        memory = tangent_memory or {}
        self._held = HeldTangent(self.strategy, self.n_gauss_points, settings.step_chord, memory)
        self.micro = micro.absent(self.n_gauss_points)  # the committed states' micro measures (n_gp,) records
        self.stats = MaterialStats(per_worker=[CallStats() for _ in range(self.pool.n_workers)])
        # Identical points get identical answers across workers (coupling.identity); with dedupe only.
        known_keys = None if states is None else states[0]
        self.identity = StateIdentity(spec, self.n_gauss_points, seeds, known_keys) if settings.dedupe else None
        self.trust_states = bool(trust_states)
        self._settling_asked = False  # settle_when "failure": fem asked in this step (settle_committed)
        selective = settings.selective
        on = selective is not None and selective.enabled
        self.selective = Selective(self.n_gauss_points, selective, settings.max_increment, memory) if on else None
        self._setup(cache_dir, threads, states)

    def _no_trial(self) -> None:
        """No trial evaluated yet: its F, P (n_gp, 2, 2), micro measures (n_gp,), noise and increments."""
        self._trial_F: np.ndarray | None = None
        self._trial_P: np.ndarray | None = None
        self.trial_micro: np.ndarray | None = None  # the last evaluation's micro measures (n_gp,)
        self._trial_noise: np.ndarray | None = None
        self._trial_increments: np.ndarray | None = None

    def _setup(self, cache_dir, threads: int, states) -> None:
        spec_dict = self.spec.to_dict()
        messages = []
        for points in self._points:
            keys = None if states is None else {int(g): states[0][int(g)] for g in points}
            shipped = None if states is None else {k: states[1][k] for k in set(keys.values())}
            messages.append(
                Setup(
                    gauss_points=tuple(int(g) for g in points),
                    spec=spec_dict,
                    seeds=None if self.seeds is None else tuple(self.seeds[g] for g in points),
                    cache_dir=None if cache_dir is None else str(cache_dir),
                    keys=keys,
                    states=shipped,
                    threads=threads,
                    trust=self.trust_states,
                    drift_floor=bool(self.settings.drift_floor),
                    settle_drift=float(self.settings.settle_drift),
                    settle_windows=int(self.settings.settle_windows),
                )
            )
        started = time.perf_counter()
        self.pool.setup(messages)
        self.recovery = Recovery(self.pool, messages)
        log.info(
            "DemMaterial: %d Gauss points on %d %s worker(s), tangent %s (delta %.1e), set up in %.1f s",
            self.n_gauss_points,
            self.pool.n_workers,
            getattr(self.pool, "kind", "custom"),
            self.strategy,
            self.delta,
            time.perf_counter() - started,
        )

    # -- the Material protocol ------------------------------------------------------------------
    def evaluate(self, F: np.ndarray, tangent: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """P (n_gp, 2, 2) and, if asked, A (n_gp, 2, 2, 2, 2) at deformation gradients F (n_gp, 2, 2)."""
        F = np.asarray(F, dtype=float)
        if F.shape != (self.n_gauss_points, 2, 2):
            raise CouplingSettingsError(f"F has shape {F.shape}, expected ({self.n_gauss_points}, 2, 2)")
        started = time.perf_counter()
        increments = self._trial_held_increments = self._increments(F)
        run = None if self.selective is None else self.selective.plan(F, self.committed_F)
        if run is not None:
            increments = self.selective.rev_increments(F, run, self._on_grid)
        same = None
        if self.identity is not None:
            increments, same = self.identity.snap(increments, SNAP_TOLERANCE, run)
        if run is None:
            self._trial_held_increments = increments
        reusing = self._held.reusing
        # A lagged or secant tangent measured on a loading branch predicts better than the affine one at rest.
        at_rest = (
            self.settings.rest_tangent == "elastic"
            and not np.any(increments)
            and not (reusing and self.strategy in ("lagged", "secant"))
        )
        want_stiffness = tangent and (self.strategy == "elastic" or at_rest)
        run_offsets = tangent and not want_stiffness and not reusing
        offsets = tangents.offsets(self.strategy, self.delta) if run_offsets else np.zeros((0, 2, 2))
        try:
            replies = self.recovery.evaluate(self._messages(increments, offsets, want_stiffness, run))
        except WorkerError as error:
            if not error.material:
                raise
            raise MaterialFailure(f"a REV could not follow its increment ({error})") from error
        P, perturbed, stiffness, measured, noise = self._gather(replies, len(offsets), want_stiffness, run)
        if same is not None:
            P, perturbed, measured, noise = P[same], perturbed[same], measured[same], noise[same]
            stiffness = None if stiffness is None else stiffness[same]
        self._trial_increments = increments
        self.stats.last.wall_time = time.perf_counter() - started
        self.stats.total.add(self.stats.last)
        self.stats.evaluations += 1
        if run is not None:  # the resting points' predicted rows, unless a verification woke some up:
            answer = self.selective.answer(F, self.committed_F, P, run, (measured, self.micro), noise)
            if answer is None:  # evaluated again with them (the others' runs: the workers' trials, no run)
                return self.evaluate(F, tangent)
            P, measured, noise = answer
        self._trial_F = F.copy()
        self.trial_micro = measured
        self._trial_noise = noise
        self._trial_P = P
        self._held.learn(self._trial_held_increments, P)
        if not tangent:
            return P, None
        A = tangents.evaluated(self.strategy, self.delta, self._trial_F, P, perturbed, stiffness, self._held)
        if run is not None:
            A = self.selective.answer_tangent(A, run)  # the resting points' own tangents
        if run_offsets:
            self._held.measured(A)
        return P, A

    def _messages(self, increments: np.ndarray, offsets: np.ndarray, stiffness: bool, run=None) -> list:
        """One Evaluate per worker (None for a worker without points) for increments (n_gp, 2, 2); with
        ``run`` (n_gp,) bool, only for the points whose REV runs."""
        return [
            Evaluate(
                gauss_points=tuple(int(g) for g in points),
                increments=increments[points],
                offsets=offsets,
                stiffness=stiffness,
                dedupe=bool(self.settings.dedupe),
                settle=self.settings.settle_when == "step" or self._settling_asked,
            )
            if len(points)
            else None
            for points in self._running(run)
        ]

    def _running(self, run) -> list[np.ndarray]:
        """Each worker's points, only those of mask ``run`` (n_gp,) unless it is None."""
        return self._points if run is None else [points[run[points]] for points in self._points]

    def _increments(self, F: np.ndarray) -> np.ndarray:
        """dF = F - F_committed (n_gp, 2, 2) on the increment grid; MaterialFailure beyond max_increment."""
        increments = F - self.committed_F
        largest = float(np.abs(increments).max())
        limit = float(self.settings.max_increment)
        if not largest <= limit:
            worst = int(np.abs(increments).reshape(self.n_gauss_points, -1).max(axis=1).argmax())
            raise MaterialFailure(
                f"Gauss point {worst} was asked for an increment of F with |dF| = {largest:.3g} "
                f"> max_increment = {limit:g} (a diverging Newton iterate)"
            )
        return self._on_grid(increments)

    def _on_grid(self, increments: np.ndarray) -> np.ndarray:
        """Increments (n_gp, 2, 2) rounded to multiples of increment_quantum."""
        quantum = self.settings.increment_quantum
        if quantum is not None:
            # Exact in binary floating point: a power-of-two scaling and an integer rounding;
            # adding 0.0 turns -0.0 into 0.0, whose bytes differ.
            increments = np.round(increments / quantum) * quantum + 0.0
        return increments

    def _gather(self, replies, n_offsets: int, want_stiffness: bool, run=None):
        """The workers' replies as P (n_gp, 2, 2), perturbed P (n_gp, m, 2, 2), stiffness (n_gp, 2, 2, 2, 2)
        or None, micro measures (n_gp,) (yade_rev.micro records), stress noise (n_gp, 2, 2); their cost goes to
        stats.last (wall time excluded) and per_worker."""
        # zeros, not empty: the rows of points whose REV did not run (selective) stay finite
        P = np.zeros((self.n_gauss_points, 2, 2))
        perturbed = np.zeros((self.n_gauss_points, n_offsets, 2, 2))
        stiffness = np.zeros((self.n_gauss_points, 2, 2, 2, 2)) if want_stiffness else None
        measured = micro.absent(self.n_gauss_points)
        noise = np.zeros((self.n_gauss_points, 2, 2))
        call = CallStats()
        for worker, (points, reply) in enumerate(zip(self._running(run), replies, strict=True)):
            if reply is None:
                continue
            P[points] = reply.stress
            perturbed[points] = reply.perturbed
            measured[points] = reply.micro
            if reply.stress_noise is not None:
                noise[points] = reply.stress_noise
            if want_stiffness:
                stiffness[points] = reply.stiffness
            call.add(dataclasses.replace(reply.stats, wall_time=0.0))
            self.stats.per_worker[worker].add(reply.stats)
        self.stats.last = call
        return P, perturbed, stiffness, measured, noise

    @property
    def void_ratio(self) -> np.ndarray:
        """(n_gp,) the committed states' void ratios (NaN before the first commit)."""
        return self.micro["void_ratio"]

    def stress_noise(self) -> np.ndarray | None:
        """(n_gp, 2, 2) how much each REV's relaxed P still moved at the end of the last evaluation's
        relaxation (yade_rev.relaxation; 0 where unknown), the scale fem maps to a residual floor."""
        return self._trial_noise

    def commit(self) -> None:
        """The last evaluated trial of every Gauss point becomes its committed state."""
        if self._trial_F is None:
            raise CallOrderError("commit() without a preceding evaluate()")
        self.recovery.commit(self._export_from_workers)
        if self.identity is not None:
            self.identity.commit(self._trial_increments)
        if self.selective is not None:
            self.selective.commit(self._trial_F, self.committed_F, self._trial_P)
        self.committed_F = self._trial_F
        self.micro = self.trial_micro
        self._trial_F = None
        self._settling_asked = False
        self._held.commit(self._trial_held_increments, self._trial_P)

    def forget_tangent(self) -> bool:
        """Drop the tangent held from earlier steps ("lagged", "secant"), which fem's predictor asks when its
        response left the trust region; whether one was held. The next one is measured afresh."""
        return self._held.forget()

    def settle_committed(self) -> bool:
        """With settle_when "failure" (and settle_drift > 0): from the next evaluation on, until the step is
        committed, the committed states that drift by more than settle_drift settle at rest before their trials
        (fem asks after a step's first failed attempt); whether they will (once a step)."""
        settings = self.settings
        if settings.settle_when != "failure" or settings.settle_drift <= 0 or self._settling_asked:
            return False
        self._settling_asked = True
        return True

    def holds_earlier_tangent(self) -> bool:
        """Whether the held tangent was measured in an earlier step (not this one's fresh tangent: after a cut,
        a predictor's refresh or in a branched run's first step)."""
        return self._held.from_earlier_step

    def revert(self) -> None:
        """Forget the trials; every Gauss point is back at its committed state."""
        self.pool.revert()
        self._trial_F = None
        self._held.revert()
        if self.selective is not None:
            self.selective.revert()

    # -- checkpoints and life cycle -------------------------------------------------------------
    def tangent_memory(self) -> dict[str, np.ndarray]:
        """What the tangent strategy carries from one step to the next (a checkpoint's ``material``): the
        held tangent (n_gp, 2, 2, 2, 2) of "lagged" and "secant", its age in steps, and the committed
        stress (n_gp, 2, 2) the next secant update starts from (coupling.held_tangent). A resume without it
        would measure a new tangent and leave the uninterrupted run's path."""
        memory = self._held.memory()
        return memory if self.selective is None else {**memory, **self.selective.memory()}

    def step_record(self) -> tuple[dict, dict]:
        """The last committed step's selective history columns and Gauss-point fields (coupling.selective;
        both empty when it is off)."""
        return ({}, {}) if self.selective is None else self.selective.record()

    def export_states(self) -> tuple[dict[int, str], dict[str, bytes]]:
        """Committed state key per Gauss point and each distinct state's bytes (for checkpoints): the
        copy the worker recovery took at the last commit when it has one, else asked of the workers."""
        copy = self.recovery.committed_states
        return copy if copy is not None else self._export_from_workers()

    def _export_from_workers(self) -> tuple[dict[int, str], dict[str, bytes]]:
        keys: dict[int, str] = {}
        states: dict[str, bytes] = {}
        for reply in self.pool.export_states():
            keys.update(reply.keys)
            for key, blob in reply.states.items():
                # Equal keys are the same state; keep the first worker's copy, whose results the
                # material gave its identical points (coupling.identity).
                states.setdefault(key, blob)
        return keys, states

    def close(self) -> None:
        """Stop the workers."""
        self.pool.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
