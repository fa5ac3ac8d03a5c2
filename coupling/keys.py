"""Naming a REV state by its history: the sample it started from and every increment committed since.

Two states whose keys are equal are bitwise identical (YADE is deterministic with one thread when every
run starts from a restored state), which is what lets a worker compute points sharing a key and an
increment once, and the driver mirror the workers' keys (coupling.identity).
"""

from __future__ import annotations

import hashlib


def state_key(*parts: bytes | str) -> str:
    """A short stable digest naming a state by what produced it."""
    digest = hashlib.blake2b(digest_size=16)
    for part in parts:
        digest.update(part.encode() if isinstance(part, str) else part)
        digest.update(b"\x00")
    return digest.hexdigest()
