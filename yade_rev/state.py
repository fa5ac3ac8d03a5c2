"""Value objects crossing yade_rev's boundary: :class:`RevState`, :class:`DeformResult`,
:class:`PreparationReport`. Plain arrays and small dataclasses, picklable.

A state's bytes are signed: an HMAC-SHA256 under this user's key (``state.key`` in ``$FEMXDEM_CACHE`` or
``~/.cache/femxdem``, 32 random bytes made 0600 on first use) follows the sha256. The sha256 tells damage
apart; the HMAC tells a state this user wrote from one made elsewhere, which :meth:`RevState.from_bytes`
refuses unless ``trust=True`` (the CLI's ``--trust-states``). Trust only skips the signature: every restore
still checks the classes and rebuilds the engine list (:mod:`yade_rev.scene`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import json
import logging
import os
import struct
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from yade_rev.errors import StateError, UntrustedStateError

log = logging.getLogger(__name__)

MAGIC_V1 = b"YADE_REV_STATE\x00\x01"  # unsigned: sha256 only (before states were signed)
MAGIC = b"YADE_REV_STATE\x00\x02"  # sha256, then HMAC-SHA256 under the user's key
_LEN = struct.Struct("<QQ")  # metadata length, payload length
_DIGEST = 32  # sha256
_SIGNATURE = 32  # HMAC-SHA256
ENV_KEY_DIR = "FEMXDEM_CACHE"
KEY_NAME = "state.key"
_KEY_BYTES = 32
_KEYS: dict[Path, bytes] = {}
TRUST_HINT = "if you trust where it comes from, pass --trust-states (trust=True)"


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


def _signature(body: bytes) -> bytes:
    return hmac.new(signing_key(), body, hashlib.sha256).digest()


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
        return body + hashlib.sha256(body).digest() + _signature(body)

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
            if not hmac.compare_digest(signature, _signature(body)):
                raise UntrustedStateError(
                    f"{source}: state signed with another key than this user's ({key_path()}), refused: {TRUST_HINT}"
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


def load_cache_entry(state_path: Path, spec_key: str) -> tuple[RevState, PreparationReport] | None:
    """The prepared reference cached at ``state_path`` (and its report beside it, ``.json``) for the spec
    ``spec_key``, or None when there is none or it is unusable (logged: the caller prepares it again)."""
    state_path = Path(state_path)
    report_path = state_path.with_suffix(".json")
    if not (state_path.is_file() and report_path.is_file()):
        return None
    try:
        state = RevState.load(state_path)
        meta = json.loads(report_path.read_text())
        if state.spec_key != spec_key or meta.get("key") != spec_key:
            raise StateError(f"{state_path}: cached state of another spec")
        return state, PreparationReport.from_dict(dict(meta["report"], from_cache=True))
    except (StateError, ValueError, KeyError, TypeError) as exc:
        log.warning("ignoring the unusable cache entry %s (%s): preparing it again", state_path, exc)
        return None


def save_cache_entry(state_path: Path, spec, state: RevState, report: PreparationReport) -> None:
    """Write a prepared reference and its report: the state first, then the report that validates the
    entry (a crash leaves no usable half)."""
    state.save(state_path)
    payload = {"key": spec.key(), "spec": spec.to_dict(), "report": report.to_dict()}
    atomic_write(Path(state_path).with_suffix(".json"), json.dumps(payload, indent=1).encode())


class RevBase:
    """What every REV engine shares (yade_rev.Rev, yade_rev.native.NativeRev): its prepared reference sample
    and report, made (or loaded from the cache) on first access by the engine's ``_make_reference`` (it sets
    ``_reference``, ``_report``); ``advance`` and ``run_at_rest`` as the engine's restore, deform and save."""

    _reference: RevState | None = None
    _report: PreparationReport | None = None
    #: The engine's cache file name prefix (``cache_dir / f"{prefix}-{spec key}.state"``).
    CACHE_PREFIX = "rev"

    @property
    def cache_path(self) -> Path:
        """The cache entry of this REV's prepared reference."""
        return self.cache_dir / f"{self.CACHE_PREFIX}-{self.spec.key()}.state"

    def _make_reference(self) -> None:
        raise NotImplementedError

    @property
    def reference(self) -> RevState:
        """The consolidated sample (F = I, P ~ -sigma0 I)."""
        if self._reference is None:
            self._make_reference()
        return self._reference

    @property
    def report(self) -> PreparationReport:
        """How the reference sample was prepared (or that it came from the cache)."""
        if self._report is None:
            self._make_reference()
        return self._report

    def advance(
        self,
        state: RevState,
        dF: np.ndarray,
        *,
        keep_state: bool = True,
        n_steps: int | None = None,
        quasi_static=None,
    ) -> tuple[DeformResult, RevState | None]:
        """Restore ``state``, apply ``F_new = state.F + dF``, relax; the result and the new state (or None).

        Always restoring first gives bitwise reproducible results. ``n_steps`` overrides the quasi-static
        step count (tangent perturbations reuse the main run's n).
        """
        t0 = time.perf_counter()
        restore_time = self.restore(state)
        result = self.deform(dF, n_steps=n_steps, quasi_static=quasi_static)
        new_state, save_time = None, 0.0
        if keep_state:
            t_save = time.perf_counter()
            new_state = self.save()
            save_time = time.perf_counter() - t_save
        result = dataclasses.replace(
            result, wall_time=time.perf_counter() - t0, restore_time=restore_time, save_time=save_time
        )
        return result, new_state

    def run_at_rest(self, n_steps: int, go_on, max_windows: int) -> list[DeformResult]:
        """The live state run on at dF = 0 for windows of ``n_steps`` while ``go_on(the window's DeformResult)``,
        at most ``max_windows``; their results. Between two, the live state becomes what its save and restore make
        (``_between_windows``): bitwise ``advance(keep_state=True)`` window after window (pending.run_on)."""
        results: list[DeformResult] = []
        while len(results) < max_windows:
            if results:
                self._between_windows()
            results.append(self.deform(np.zeros((2, 2)), n_steps=n_steps))
            if not go_on(results[-1]):
                break
        return results

    def _between_windows(self) -> None:  # a save and a restore, unless the engine knows a cheaper way
        self.restore(self.save())
