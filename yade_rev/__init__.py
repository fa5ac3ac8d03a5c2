"""yade_rev: one periodic 2D granular REV simulated by YADE 2023.02a.

This package owns everything YADE: no other package imports ``yade`` except through it.
Importing it locates YADE (a clear error names the fix when it is missing); YADE itself is
loaded on first use, with one OpenMP thread per process unless told otherwise
(:func:`set_threads` or ``$YADE_REV_THREADS``).
"""

from yade_rev._finder import YADE_PATH, YadeNotFoundError, set_threads, yade, yade_threads
from yade_rev.errors import DeformationError, RelaxationError, RevError, SpecError, StateError
from yade_rev.factory import make_rev
from yade_rev.inspection import Contacts
from yade_rev.rev import Rev, default_cache_dir, first_piola
from yade_rev.spec import KNOWN_EFFECTS, QuasiStatic, RevSpec
from yade_rev.state import DeformResult, PreparationReport, RevState

__all__ = [
    "KNOWN_EFFECTS",
    "YADE_PATH",
    "Contacts",
    "DeformResult",
    "DeformationError",
    "PreparationReport",
    "QuasiStatic",
    "RelaxationError",
    "Rev",
    "RevError",
    "RevSpec",
    "RevState",
    "SpecError",
    "StateError",
    "YadeNotFoundError",
    "default_cache_dir",
    "first_piola",
    "make_rev",
    "set_threads",
    "yade",
    "yade_threads",
]
