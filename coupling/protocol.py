"""Messages between the FEM side and the workers that own Gauss-point REV states.

Every message is a small frozen dataclass that pickles to a few kilobytes: Gauss-point ids and
small arrays travel, REV states do not (except in `Setup` when resuming and in `StatesReply`
for checkpoints). Each message carries the protocol version; a worker refuses any other. The cost
records the replies carry (``CallStats``) and the material sums (``MaterialStats``) live here too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from coupling.errors import ProtocolError

PROTOCOL_VERSION = 1


def check_version(message) -> None:
    """Raise ProtocolError unless ``message`` speaks this protocol version."""
    version = getattr(message, "version", None)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"{type(message).__name__} has protocol version {version!r}, expected {PROTOCOL_VERSION}")


@dataclass(frozen=True)
class Setup:
    """Create the committed states of the Gauss points a worker owns.

    spec: ``RevSpec.to_dict()``; seeds: one REV seed per owned Gauss point (heterogeneous field)
    or None (every point starts from the spec's sample); keys/states: committed state keys per
    point and the state bytes by key, when resuming from a checkpoint (then seeds are ignored);
    trust: accept states not signed by this user's key (the CLI's --trust-states; the scene checks of
    yade_rev still apply); drift_floor: a spec without relaxation reports as each trial's stress noise its
    committed state's drift (coupling.settling.Settling.drift); settle_drift: > 0, a committed state
    drifting by more than this fraction of its |P| is replaced by its drift run's end
    (coupling.settling.Settling.settle), run on for up to settle_windows windows of min_steps while the last
    one drifted by as much.
    """

    gauss_points: tuple[int, ...]
    spec: dict
    seeds: tuple[int, ...] | None = None
    cache_dir: str | None = None
    keys: dict[int, str] | None = None
    states: dict[str, bytes] | None = None
    threads: int = 1
    trust: bool = False
    drift_floor: bool = False
    settle_drift: float = 0.0
    settle_windows: int = 1
    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class Evaluate:
    """Trial runs for some owned Gauss points.

    increments: (n, 2, 2) dF of each point from its committed F; offsets: (m, 2, 2) added to
    each increment for the tangent runs (m = 0, 4 or 8); stiffness: also return the affine
    contact stiffness after the main run; dedupe: compute identical (state, increment) pairs once; settle: let
    drifting committed states settle first (coupling.settling.Settling.settle, with the Setup's settle_drift).
    """

    gauss_points: tuple[int, ...]
    increments: np.ndarray
    offsets: np.ndarray
    stiffness: bool = False
    dedupe: bool = True
    settle: bool = True
    version: int = PROTOCOL_VERSION


@dataclass
class CallStats:
    """What a call cost: REV runs done and saved, DEM steps, and where the wall time went (s); settled: the
    committed states that ran on at rest because they drifted (coupling.settling.Settling.settle)."""

    runs: int = 0
    saved_runs: int = 0
    dem_steps: int = 0
    relax_steps: int = 0
    wall_time: float = 0.0
    step_time: float = 0.0
    restore_time: float = 0.0
    save_time: float = 0.0
    settled: int = 0

    def add(self, other: CallStats) -> None:
        """Accumulate ``other`` into this record."""
        for name in self.__dataclass_fields__:
            setattr(self, name, getattr(self, name) + getattr(other, name))

    def as_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


@dataclass
class MaterialStats:
    """Cumulative cost of a DemMaterial, in total and per worker, plus the last call's."""

    total: CallStats = field(default_factory=CallStats)
    last: CallStats = field(default_factory=CallStats)
    per_worker: list[CallStats] = field(default_factory=list)
    evaluations: int = 0
    wall_time: float = 0.0

    def as_dict(self) -> dict:
        return {
            "total": self.total.as_dict(),
            "per_worker": [w.as_dict() for w in self.per_worker],
            "evaluations": self.evaluations,
            "wall_time": self.wall_time,
        }


@dataclass(frozen=True)
class EvaluateReply:
    """Results for the points of an `Evaluate`, in its order.

    stress: (n, 2, 2) first Piola-Kirchhoff P after the main run; perturbed: (n, m, 2, 2) P after
    each offset run; stiffness: (n, 2, 2, 2, 2) affine contact stiffness S after the main run, or None;
    stress_noise: (n, 2, 2) the main run's stress noise (yade_rev.relaxation), or None (not measured);
    micro: (n,) each main run's end's micro measures, records of yade_rev.micro.MICRO_DTYPE (void ratio,
    coordination, fabric, rotation, sliding fraction: one record a trial, 64 bytes).
    """

    worker: int
    stress: np.ndarray
    perturbed: np.ndarray
    stiffness: np.ndarray | None
    micro: np.ndarray
    stats: CallStats = field(default_factory=CallStats)
    stress_noise: np.ndarray | None = None
    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class Commit:
    """The last evaluated trial of every owned point becomes its committed state."""

    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class Revert:
    """Forget every trial; back to the committed states (step cutting)."""

    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class ExportStates:
    """Ask for the committed states (for a checkpoint): they leave the worker only here."""

    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class StatesReply:
    """Committed state key of each owned point and the state bytes by key (shared states once)."""

    worker: int
    keys: dict[int, str]
    states: dict[str, bytes]
    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class Ack:
    """A worker's answer to Setup, Commit and Revert."""

    worker: int
    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class Shutdown:
    """Stop the worker."""

    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class Logged:
    """A worker process's reply with the log records it emitted while making it (INFO and above): its own
    log is not the run's, so they travel with the reply and the pool logs them on the FEM side
    (coupling.pools.delivered). records: (level, logger name, message) each, at most MAX_LOG_RECORDS."""

    reply: object
    records: tuple[tuple[int, str, str], ...]
    dropped: int = 0
    version: int = PROTOCOL_VERSION


#: A bound on the records one reply carries (a REV warning repeated per run must not flood the pipe).
MAX_LOG_RECORDS = 100


@dataclass(frozen=True)
class Failure:
    """A worker could not carry out a request: the exception's type, text and traceback; ``material``:
    the REV itself failed (a yade_rev.RevError: an increment it cannot follow), which fem treats as a
    failed evaluation (a step cut), not as a broken worker."""

    worker: int
    error: str
    traceback: str
    material: bool = False
    version: int = PROTOCOL_VERSION
