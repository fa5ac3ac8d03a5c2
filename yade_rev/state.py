"""Value objects crossing yade_rev's boundary: :class:`RevState`, :class:`DeformResult`,
:class:`PreparationReport`. Plain arrays and small dataclasses, picklable.

A state's bytes are signed: an HMAC-SHA256 under this user's key (:mod:`yade_rev.signing`) follows the
sha256. The sha256 tells damage apart; the HMAC tells a state this user wrote from one made elsewhere,
which :meth:`RevState.from_bytes` refuses unless ``trust=True`` (the CLI's ``--trust-states``). Trust only
skips the signature: every restore still checks the classes and rebuilds the engine list
(:mod:`yade_rev.restore_gate`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from yade_rev import signing
from yade_rev.errors import StateError, UntrustedStateError
from yade_rev.files import atomic_write

MAGIC_V1 = b"YADE_REV_STATE\x00\x01"  # unsigned: sha256 only (before states were signed)
MAGIC = b"YADE_REV_STATE\x00\x02"  # sha256, then HMAC-SHA256 under the user's key
_LEN = struct.Struct("<QQ")  # metadata length, payload length
_DIGEST = 32  # sha256
_SIGNATURE = 32  # HMAC-SHA256
TRUST_HINT = "if you trust where it comes from, pass --trust-states (trust=True)"


def _frozen_array(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float, copy=True)
    if arr.shape != (2, 2):
        raise StateError(f"expected a (2, 2) tensor, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class RevState:
    """An opaque, restorable snapshot of one REV: small metadata plus YADE's serialised scene.

    ``F`` is the cell's deformation gradient with respect to the reference (consolidated) sample,
    ``cauchy`` the 2D Cauchy stress (tension positive, force per length), ``P = J cauchy F^-T``,
    ``spec_key`` the :meth:`RevSpec.key` of the sample it belongs to, ``payload`` YADE's
    ``Omega.sceneToString()`` bytes, ``iteration`` YADE's step counter at the snapshot.
    """

    F: np.ndarray
    P: np.ndarray
    cauchy: np.ndarray
    spec_key: str
    payload: bytes = field(repr=False)
    iteration: int = 0

    def __post_init__(self) -> None:
        for name in ("F", "P", "cauchy"):
            object.__setattr__(self, name, _frozen_array(getattr(self, name)))
        if not isinstance(self.payload, bytes) or not self.payload:
            raise StateError("RevState.payload: expected non-empty bytes (YADE's sceneToString output)")

    def __reduce__(self):  # frozen arrays pickle as writable copies otherwise; keep it explicit
        return (
            RevState,
            (
                np.array(self.F),
                np.array(self.P),
                np.array(self.cauchy),
                self.spec_key,
                self.payload,
                self.iteration,
            ),
        )

    @property
    def nbytes(self) -> int:
        return len(self.payload)

    # -- bytes and files --------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """MAGIC | lengths | JSON metadata | payload | sha256 of all that precedes | HMAC of the same."""
        meta = json.dumps(
            {
                "F": self.F.tolist(),
                "P": self.P.tolist(),
                "cauchy": self.cauchy.tolist(),
                "spec_key": self.spec_key,
                "iteration": self.iteration,
                "format": 2,
            },
            sort_keys=True,
        ).encode()
        body = MAGIC + _LEN.pack(len(meta), len(self.payload)) + meta + self.payload
        return body + hashlib.sha256(body).digest() + signing.signature(body)

    @classmethod
    def from_bytes(cls, data: bytes, *, source: str = "bytes", trust: bool = False) -> RevState:
        """Check and read :meth:`to_bytes` output. A state not signed by this user's key (unsigned, or
        signed elsewhere) raises :class:`UntrustedStateError` unless ``trust``."""
        data = bytes(data)
        signed = data.startswith(MAGIC)
        if not signed and not data.startswith(MAGIC_V1):
            raise StateError(
                f"{source}: not a yade_rev state (expected the header {MAGIC!r}, got {data[: len(MAGIC)]!r})"
            )
        head = len(MAGIC) + _LEN.size
        tail = _DIGEST + (_SIGNATURE if signed else 0)
        if len(data) < head + tail:
            raise StateError(f"{source}: truncated state ({len(data)} bytes, expected at least {head + tail})")
        n_meta, n_payload = _LEN.unpack_from(data, len(MAGIC))
        expected = head + n_meta + n_payload + tail
        if len(data) != expected:
            raise StateError(f"{source}: state of {len(data)} bytes, expected {expected} (truncated or padded)")
        n_body = head + n_meta + n_payload
        body, digest, signature = data[:n_body], data[n_body : n_body + _DIGEST], data[n_body + _DIGEST :]
        if hashlib.sha256(body).digest() != digest:
            raise StateError(f"{source}: checksum mismatch (the state is corrupt)")
        if not trust:
            if not signed:
                raise UntrustedStateError(
                    f"{source}: unsigned state (written before states were signed, or by another tool), "
                    f"refused: {TRUST_HINT}"
                )
            if not hmac.compare_digest(signature, signing.signature(body)):
                raise UntrustedStateError(
                    f"{source}: state signed with another key than this user's ({signing.key_path()}), "
                    f"refused: {TRUST_HINT}"
                )
        try:
            meta = json.loads(body[head : head + n_meta])
        except ValueError as exc:
            raise StateError(f"{source}: unreadable metadata ({exc})") from exc
        payload = body[head + n_meta :]
        return cls(
            F=meta["F"],
            P=meta["P"],
            cauchy=meta["cauchy"],
            spec_key=meta["spec_key"],
            payload=payload,
            iteration=int(meta.get("iteration", 0)),
        )

    def save(self, path: str | os.PathLike) -> Path:
        """Write the state atomically (temporary file, then rename)."""
        path = Path(path)
        atomic_write(path, self.to_bytes())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, *, trust: bool = False) -> RevState:
        """Read a state file (see :meth:`from_bytes` for ``trust``)."""
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise StateError(f"{path}: cannot read the state file ({exc})") from exc
        return cls.from_bytes(data, source=str(path), trust=trust)


@dataclass(frozen=True, eq=False)
class DeformResult:
    """The outcome of one increment. Stresses 2D, tension positive, force per length.

    ``dem_steps``: steps of the loading phase (including the one step that completes the deferred
    velGrad); ``relax_steps``: steps of the relaxation; ``unbalanced``: the final unbalanced-force ratio;
    ``stress_noise`` (2, 2): the half-range of P over the relaxation's last readings (yade_rev.relaxation).
    Times in seconds: ``wall_time`` whole call; ``step_time`` inside the O.step() loops only;
    ``restore_time`` / ``save_time`` the state switching around it.
    """

    F: np.ndarray
    cauchy: np.ndarray
    P: np.ndarray
    dem_steps: int
    relax_steps: int
    unbalanced: float
    wall_time: float
    step_time: float
    restore_time: float = 0.0
    save_time: float = 0.0
    stress_noise: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))

    def __post_init__(self) -> None:
        for name in ("F", "cauchy", "P", "stress_noise"):
            object.__setattr__(self, name, _frozen_array(getattr(self, name)))

    @property
    def total_steps(self) -> int:
        return self.dem_steps + self.relax_steps


@dataclass(frozen=True, eq=False)
class PreparationReport:
    """What the preparation produced: the consolidated sample at sigma0."""

    n_discs: int
    porosity: float
    void_ratio: float
    coordination: float
    rattlers: float
    unbalanced: float
    pressure: float
    sigma: np.ndarray
    isotropy_error: float
    steps: int
    wall_time: float
    timestep: float
    from_cache: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _frozen_array(self.sigma))

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["sigma"] = np.asarray(self.sigma).tolist()
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PreparationReport:
        return cls(**data)
