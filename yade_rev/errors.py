"""The exceptions of yade_rev (one module, as in meshio's ``_exceptions``).

Every message names the bad value and what was expected.
"""

from __future__ import annotations


class RevError(Exception):
    """Base class of every error raised by yade_rev."""


class SpecError(RevError, ValueError):
    """An invalid REV or quasi-static specification."""


class DeformationError(RevError, ValueError):
    """An increment of the deformation gradient that cannot be applied (bad shape, inverts the cell)."""


class StateError(RevError):
    """A state that cannot be restored: corrupt bytes, a foreign file, or a state of another spec."""


class UntrustedStateError(StateError):
    """A state not signed by this user's key (unsigned, or made elsewhere): refused unless trusted."""


class UnsafeStateError(StateError):
    """A state holding what a REV never needs: a class off the allow-list, or code (a PyRunner, a label)."""


class RelaxationError(RevError):
    """Relaxation or consolidation did not reach its tolerance within its step budget."""


class ThreadsError(RevError, ValueError):
    """A YADE thread count that is not a positive int, or differs from the one YADE was loaded with."""


class PackingError(RevError, RuntimeError):
    """The random loose packing of a new sample could not place a disc."""


class YadeNotFoundError(RevError, ImportError):
    """YADE's Python library is not installed where we looked."""
