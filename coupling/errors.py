"""Exceptions of the coupling package: every error coupling raises is a ``CouplingError``.

Classes that stand for a bad value also derive from ``ValueError`` (callers and tests that catch
``ValueError`` keep working); fem's ``MaterialFailure`` stays what DemMaterial raises for fem to cut a
step (that is fem's contract, not an error of coupling).
"""

from __future__ import annotations


class CouplingError(Exception):
    """Base class of coupling errors."""


class CouplingSettingsError(CouplingError, ValueError):
    """An argument of DemMaterial, a pool, a tangent strategy or run_two_scale that cannot be used as given."""


class CallOrderError(CouplingError, RuntimeError):
    """A method called out of order (``commit()`` with no evaluation to commit)."""


class ProtocolError(CouplingError):
    """A message between the FEM side and a worker is malformed or of another protocol version."""


class WorkerError(CouplingError):
    """A worker failed while computing Gauss points; carries the worker's traceback text. ``material``:
    its REV could not follow an increment (a yade_rev.RevError), not a broken worker."""

    def __init__(self, worker: int, message: str, *, material: bool = False):
        super().__init__(f"worker {worker}: {message}")
        self.worker = worker
        self.material = material


class WorkerDied(WorkerError):
    """A worker process ended (killed, crashed) while the driver waited for it; the other workers' replies
    of that exchange were read, so the pool is consistent and the worker can be replaced."""

    def __init__(self, worker: int, message: str, replies: list | None = None):
        super().__init__(worker, message)
        self.replies = replies


class RunInterrupted(CouplingError):
    """The run was asked to stop (SIGINT, SIGTERM: coupling.run.stop_on_signals) and stopped after a
    converged step, saved with a checkpoint: ``--resume`` continues it."""

    def __init__(self, step: int):
        super().__init__(f"interrupted after step {step} (saved with its checkpoint: continue with --resume)")
        self.step = step


class RunFileError(CouplingError):
    """A run file (run.h5) that is missing, unreadable, or of a format this code cannot read."""


class CheckpointError(CouplingError):
    """A checkpoint is missing, corrupt, or belongs to another configuration."""
