"""Value objects crossing yade_rev's boundary: :class:`RevState`, :class:`DeformResult`,
:class:`PreparationReport`. Plain arrays and small dataclasses, picklable."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from yade_rev.errors import StateError

MAGIC = b"YADE_REV_STATE\x00\x01"
_LEN = struct.Struct("<QQ")  # metadata length, payload length
_DIGEST = 32  # sha256


def _frozen_array(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float, copy=True)
    if arr.shape != (2, 2):
        raise StateError(f"expected a (2, 2) tensor, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename: never half written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
        """MAGIC | lengths | JSON metadata | payload | sha256 of all that precedes."""
        meta = json.dumps(
            {
                "F": self.F.tolist(),
                "P": self.P.tolist(),
                "cauchy": self.cauchy.tolist(),
                "spec_key": self.spec_key,
                "iteration": self.iteration,
                "format": 1,
            },
            sort_keys=True,
        ).encode()
        body = MAGIC + _LEN.pack(len(meta), len(self.payload)) + meta + self.payload
        return body + hashlib.sha256(body).digest()

    @classmethod
    def from_bytes(cls, data: bytes, *, source: str = "bytes") -> RevState:
        data = bytes(data)
        if not data.startswith(MAGIC):
            raise StateError(
                f"{source}: not a yade_rev state (expected the header {MAGIC!r}, got {data[: len(MAGIC)]!r})"
            )
        head = len(MAGIC) + _LEN.size
        if len(data) < head + _DIGEST:
            raise StateError(f"{source}: truncated state ({len(data)} bytes, expected at least {head + _DIGEST})")
        n_meta, n_payload = _LEN.unpack_from(data, len(MAGIC))
        expected = head + n_meta + n_payload + _DIGEST
        if len(data) != expected:
            raise StateError(f"{source}: state of {len(data)} bytes, expected {expected} (truncated or padded)")
        body, digest = data[:-_DIGEST], data[-_DIGEST:]
        if hashlib.sha256(body).digest() != digest:
            raise StateError(f"{source}: checksum mismatch (the state is corrupt)")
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
    def load(cls, path: str | os.PathLike) -> RevState:
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise StateError(f"{path}: cannot read the state file ({exc})") from exc
        return cls.from_bytes(data, source=str(path))


@dataclass(frozen=True, eq=False)
class DeformResult:
    """The outcome of one increment. Stresses 2D, tension positive, force per length.

    ``dem_steps``: steps of the loading phase (including the one step that completes the deferred
    velGrad); ``relax_steps``: steps of the relaxation; ``unbalanced``: the final unbalanced-force ratio.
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

    def __post_init__(self) -> None:
        for name in ("F", "cauchy", "P"):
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
