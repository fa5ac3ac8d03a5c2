"""Exceptions of the coupling package."""

from __future__ import annotations


class CouplingError(Exception):
    """Base class of coupling errors."""


class ProtocolError(CouplingError):
    """A message between the FEM side and a worker is malformed or of another protocol version."""


class WorkerError(CouplingError):
    """A worker failed while computing Gauss points; carries the worker's traceback text."""

    def __init__(self, worker: int, message: str):
        super().__init__(f"worker {worker}: {message}")
        self.worker = worker


class CheckpointError(CouplingError):
    """A checkpoint is missing, corrupt, or belongs to another configuration."""
