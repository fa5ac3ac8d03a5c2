"""yade_rev: one periodic 2D granular REV simulated by YADE 2023.02a.

This package owns everything YADE: no other package imports ``yade`` except through it.
Importing it locates YADE (a clear error names the fix when it is missing); YADE itself is
loaded on first use, with one OpenMP thread per process unless told otherwise
(:func:`set_threads` or ``$YADE_REV_THREADS``).

State files. A saved YADE scene is code: it brings its own engine list (a ``PyRunner`` runs Python at
every step) and YADE runs its engine labels as Python while loading it. A :class:`RevState`'s bytes are
therefore signed with this user's key (HMAC-SHA256, ``state.key`` in ``$FEMXDEM_CACHE`` or
``~/.cache/femxdem``, made 0600 on first use); :meth:`RevState.from_bytes` and :meth:`RevState.load`
refuse an unsigned or foreign state (:class:`UntrustedStateError`) unless ``trust=True``
(``--trust-states``). Every :meth:`Rev.restore`, trusted or not, refuses a scene naming a class off
``restore_gate.ALLOWED_CLASSES`` or running Python (:class:`UnsafeStateError`) and replaces the engine list by
the spec's (bitwise the same trajectory); no DEM step of a REV may run Python. Cost: 1-2 ms on an
18-24 ms restore of 400 discs (``bench/bench_state_check.py``).

Live scenes (:mod:`yade_rev.live`). A state this process has just saved or restored stays live in its YADE
scene (in one of several with ``$YADE_REV_LIVE_SCENES``); restoring it again is a fresh engine list, bitwise
the full restore, because a run ends (and a save starts) by erasing the potential contacts that a saved
scene never holds.
"""

from yade_rev._finder import YADE_PATH, YadeNotFoundError, limit_blas_threads, omega, set_threads, yade, yade_threads
from yade_rev.errors import (
    DeformationError,
    PackingError,
    RelaxationError,
    RevError,
    SpecError,
    StateError,
    ThreadsError,
    UnsafeStateError,
    UntrustedStateError,
)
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
    "PackingError",
    "PreparationReport",
    "QuasiStatic",
    "RelaxationError",
    "Rev",
    "RevError",
    "RevSpec",
    "RevState",
    "SpecError",
    "StateError",
    "ThreadsError",
    "UnsafeStateError",
    "UntrustedStateError",
    "YadeNotFoundError",
    "default_cache_dir",
    "first_piola",
    "limit_blas_threads",
    "make_rev",
    "omega",
    "set_threads",
    "yade",
    "yade_threads",
]
