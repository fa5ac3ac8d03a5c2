"""This user's state-signing key and the signature it gives a state's bytes.

A saved state is code for YADE (a restore runs what the scene names), so a state this user wrote must be
told apart from one made elsewhere: its bytes carry an HMAC-SHA256 under this user's key, 32 random bytes
in ``state.key`` (in ``$FEMXDEM_CACHE`` or ``~/.cache/femxdem``), made 0600 on first use.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import tempfile
from pathlib import Path

from yade_rev.errors import StateError

log = logging.getLogger(__name__)

ENV_KEY_DIR = "FEMXDEM_CACHE"
KEY_NAME = "state.key"
_KEY_BYTES = 32
_KEYS: dict[Path, bytes] = {}


def key_path() -> Path:
    """Where this user's state-signing key lives: ``$FEMXDEM_CACHE/state.key`` or ``~/.cache/femxdem/state.key``."""
    env = os.environ.get(ENV_KEY_DIR)
    return (Path(env) if env else Path.home() / ".cache" / "femxdem") / KEY_NAME


def signing_key() -> bytes:
    """This user's key (created 0600 on first use; read once per process and path)."""
    path = key_path()
    if path not in _KEYS:
        _KEYS[path] = _read_or_create_key(path)
    return _KEYS[path]


def _read_or_create_key(path: Path) -> bytes:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            # Written in full under a temporary name, then linked: a concurrent process sees no half key,
            # and of two racing creators the first link wins and both use its key.
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
            try:
                os.fchmod(fd, 0o600)
                with os.fdopen(fd, "wb") as fh:
                    fh.write(os.urandom(_KEY_BYTES))
                    fh.flush()
                    os.fsync(fh.fileno())
                os.link(tmp, path)
            except FileExistsError:
                pass
            finally:
                Path(tmp).unlink(missing_ok=True)
        key = path.read_bytes()
        mode = path.stat().st_mode & 0o777
    except OSError as exc:
        raise StateError(
            f"{path}: cannot create or read the state-signing key ({exc}): expected a writable folder "
            f"(set ${ENV_KEY_DIR} to one)"
        ) from exc
    if len(key) != _KEY_BYTES:
        raise StateError(f"{path}: state-signing key of {len(key)} bytes, expected {_KEY_BYTES} (delete it to renew)")
    if mode & 0o077:
        log.warning("%s: the state-signing key is readable by others (mode %o): expected 600", path, mode)
    return key


def signature(body: bytes) -> bytes:
    """The HMAC-SHA256 of ``body`` under this user's key (32 bytes)."""
    return hmac.new(signing_key(), body, hashlib.sha256).digest()
