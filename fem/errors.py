"""The one exceptions module of ``fem``: every error names the bad value and the expected one."""

from __future__ import annotations

from typing import Any


class FemError(Exception):
    """Base class of every error raised by ``fem``."""


class SettingsError(FemError, ValueError):
    """A configuration value is out of range or of the wrong kind."""


class MeshError(FemError, ValueError):
    """A mesh is malformed: wrong shapes, inverted or degenerate elements, unsupported cells."""


class BoundaryError(FemError, ValueError):
    """A boundary condition names an unknown set, contradicts another one, or is malformed."""


class MaterialError(FemError, ValueError):
    """A material broke the Material protocol (wrong output shape or type)."""


class MaterialFailure(FemError):
    """Raised by a material's ``evaluate`` to say it could not compute the response (e.g. a REV that
    failed to relax). The solver treats it like NaN output: the step is reverted and cut."""


class EquilibriumError(FemError):
    """The reference state with its initial stress is not balanced by the boundary loads at lam = 0."""


class AttemptFailed(FemError):
    """One Newton attempt of a load step failed: an unusable iterate (an inverted Gauss point, a failed or
    non-finite material evaluation, a singular tangent), divergence, a stall or no convergence. The solver
    reverts the material and cuts the increment. ``outcome`` names the reason (a ``fem.iterates.Outcome``)
    when Newton's convergence test gave it, None for an unusable iterate."""

    def __init__(self, message: str, outcome: Any = None):
        super().__init__(message)
        self.outcome = outcome


class ConvergenceError(FemError):
    """Newton could not converge even with the smallest allowed increment.

    Attributes:
        last_state: the SolverState of the last converged step (restartable).
        history: the StepRecord list of the converged steps of this solve.
    """

    def __init__(self, message: str, last_state: Any, history: list):
        super().__init__(message)
        self.last_state = last_state
        self.history = history


def require(condition: bool, message: str) -> None:
    """Raise SettingsError(message) unless condition holds (the check of every settings dataclass)."""
    if not condition:
        raise SettingsError(message)


def unknown_name(kind: str, name: str, known) -> str:
    """Message for an unknown named set that lists the known ones."""
    return f"unknown {kind} {name!r}; known {kind}s: {sorted(known)}"
