"""The case format's sections of the DEM material: its tangent and where its REVs run (the pool, the drift
floor and the settling of collapsing REVs). Frozen dataclasses checked in ``__post_init__`` (one-line
:class:`CaseError`), turned into coupling.DemSettings by cases.runner.
"""

from __future__ import annotations

from dataclasses import dataclass

from cases.errors import CaseError
from cases.schema import one_of, positive

TANGENTS = ("forward", "central", "modified", "lagged", "secant", "elastic")
POOLS = ("process", "inprocess", "mpi")
SETTLE_WHEN = ("step", "failure")  # coupling.settings.SETTLE_WHEN


@dataclass(frozen=True)
class TangentConfig:
    """The DEM material's tangent (coupling.DemSettings' tangent, delta) and its |dF| guard."""

    kind: str = "forward"
    """How the REVs' tangent is measured: forward or central differences of F, modified (forward at a step's
    first tangent only), lagged (a forward tangent reused over the next steps), secant (forward once, then
    Broyden-updated from every REV run), elastic (the contact stiffness, no extra run)."""
    delta: float | None = None
    """[- (entry of F)] The perturbation of F of the finite-difference tangents; unset: coupling's default."""
    max_dF: float | None = None
    """[- (entry of F)] The largest |dF| entry one Newton iterate may ask of a Gauss point (coupling.DemSettings'
    max_increment; unset: its default): beyond it the iterate is refused before any REV run."""
    step_chord: bool = False
    """"secant" only: after each step the held tangent is updated once more by the step's chord (coupling.DemSettings'
    step_chord), so that the next step's predictor uses the last step's response."""

    def __post_init__(self) -> None:
        one_of(self.kind, TANGENTS, "tangent.kind")
        if self.step_chord and self.kind != "secant":
            raise CaseError(f"tangent.step_chord = true needs tangent.kind = 'secant', got {self.kind!r}")
        if self.delta is not None:
            positive(self.delta, "tangent.delta")
        if self.max_dF is not None:
            positive(self.max_dF, "tangent.max_dF")


@dataclass(frozen=True)
class PoolConfig:
    """Where the Gauss points' REVs run (coupling.make_pool)."""

    kind: str = "process"
    """process (worker processes on this machine), inprocess (in the driver, for tests) or mpi (the ranks of an
    mpiexec launch)."""
    workers: int | None = None
    """[processes] Worker processes (mpi: must equal the launch's ranks - 1); unset: one per core (process),
    one (inprocess), the launch's ranks - 1 (mpi)."""
    dedupe: bool = True
    """Gauss points of equal state and equal increment share one REV run (every point of a homogeneous test)."""
    heterogeneous_seeds: bool = False
    """Each Gauss point g starts from its own sample, seed rev.seed + g (a heterogeneous specimen)."""
    settle_drift: float = 0.0
    """[- (fraction of |P|)] REVs that do not relax: a committed state drifting at rest by more than this fraction
    of its |P| runs on at its fixed F before the next step (coupling.DemSettings' settle_drift); 0: never."""
    settle_windows: int = 1
    """[windows of rev.quasi_static.min_steps] The most windows a settling runs on, stopping after the first
    that drifts by less."""
    settle_when: str = "step"
    """step (before every step's trials) or failure (only after a step's first failed attempt, then the same
    increment is tried again: coupling.DemSettings' settle_when)."""
    drift_floor: bool = False
    """REVs that do not relax measure, as their stress noise, each committed state's drift over
    rev.quasi_static.min_steps at dF = 0 (one more run per committed state and step): the floor that
    solver.floor_acceptance and solver.floor_multiple read (coupling.DemSettings' drift_floor)."""

    def __post_init__(self) -> None:
        one_of(self.kind, POOLS, "pool.kind")
        if self.workers is not None:
            positive(self.workers, "pool.workers")
        if not (isinstance(self.settle_drift, int | float) and 0 <= self.settle_drift < 1):
            raise CaseError(f"pool.settle_drift must be a number in [0, 1), got {self.settle_drift!r}")
        positive(self.settle_windows, "pool.settle_windows")
        one_of(self.settle_when, SETTLE_WHEN, "pool.settle_when")
