"""The plain-array state of a native REV (:class:`Sample`) and its deterministic byte form.

A :class:`Sample` is what crosses between engines: YADE's side (``yade_rev.export``) fills one from a
live scene, the native engine starts from one and gives one back. Nothing here knows YADE.

Conventions (the same as YADE's periodic cell): ``h`` (2, 2) holds the cell vectors as columns, ``F`` the
cell's deformation gradient from the reference; a contact ``(i, j, k)`` joins disc i to the image of disc
j shifted by ``h @ k`` (YADE's ``cellDist``), its branch vector is ``x[j] + h @ k - x[i]`` and its normal
points from i to j; ``ft`` is the tangential force on j along ``t = (-n_y, n_x)``.
"""

from __future__ import annotations

import dataclasses
import json
import struct
from dataclasses import dataclass, field

import numpy as np

from yade_rev.errors import StateError

MAGIC = b"NATIVE_DEM_SAMPLE\x00\x01"
_LEN = struct.Struct("<Q")

#: Per-disc arrays and their trailing shapes.
DISC_FIELDS = {"x": (2,), "w": (2,), "omega": (), "theta": (), "radius": (), "mass": (), "inertia": ()}
#: Per-contact arrays (history carried from one run to the next).
CONTACT_FIELDS = {"i": (), "j": (), "k": (2,), "ft": ()}
INT_FIELDS = ("i", "j", "k")


@dataclass(eq=False)
class Sample:
    """Discs, cell and contact history of one periodic 2D REV (n discs, m contacts).

    ``x`` (n, 2) centres (any periodic image); ``w`` (n, 2) velocities relative to the affine field
    ``L x`` (YADE's ``bodyFluctuationVel``); ``omega``, ``theta`` (n,) spin and rotation angle;
    ``radius``, ``mass``, ``inertia`` (n,); ``h``, ``F`` (2, 2); contacts ``i``, ``j`` (m,) ints,
    ``k`` (m, 2) ints, ``ft`` (m,) tangential force. ``time`` and ``iteration`` count the simulated
    time and steps. Gear's higher derivatives are not part of a sample: a run from a sample starts
    them at zero (samples are taken at rest, after relaxation).
    """

    x: np.ndarray
    w: np.ndarray
    omega: np.ndarray
    theta: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    h: np.ndarray
    F: np.ndarray = field(default_factory=lambda: np.eye(2))
    i: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    j: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    k: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    ft: np.ndarray = field(default_factory=lambda: np.zeros(0))
    time: float = 0.0
    iteration: int = 0

    def __post_init__(self) -> None:
        n = np.asarray(self.radius).shape[0] if np.ndim(self.radius) == 1 else -1
        if n < 1:
            raise StateError(f"Sample.radius: expected a non-empty (n,) array, got shape {np.shape(self.radius)}")
        for name, tail in DISC_FIELDS.items():
            self._check(name, (n, *tail), float)
        m = np.asarray(self.i).shape[0] if np.ndim(self.i) == 1 else -1
        for name, tail in CONTACT_FIELDS.items():
            self._check(name, (m, *tail), np.int64 if name in INT_FIELDS else float)
        self._check("h", (2, 2), float)
        self._check("F", (2, 2), float)
        if not np.linalg.det(self.h) > 0:
            raise StateError(f"Sample.h = {self.h.tolist()}: expected a cell with det h > 0")
        if np.any(self.radius <= 0) or np.any(self.mass <= 0) or np.any(self.inertia <= 0):
            raise StateError("Sample: expected positive radii, masses and inertias")
        if m and (self.i.min() < 0 or self.j.max() >= n or np.any(self.i >= self.j)):
            raise StateError(f"Sample contacts: expected 0 <= i < j < {n} (canonical order)")

    def _check(self, name: str, shape: tuple[int, ...], dtype) -> None:
        arr = np.array(getattr(self, name), dtype=dtype)
        if arr.shape != shape:
            raise StateError(f"Sample.{name}: expected shape {shape}, got {arr.shape}")
        if dtype is float and not np.all(np.isfinite(arr)):
            raise StateError(f"Sample.{name}: expected finite values")
        setattr(self, name, arr)

    @property
    def n(self) -> int:
        return len(self.radius)

    def copy(self) -> Sample:
        return dataclasses.replace(self, **{f.name: np.copy(getattr(self, f.name)) for f in _array_fields()})

    # -- bytes -------------------------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """MAGIC | header length | JSON header (names, dtypes, shapes, scalars) | raw arrays, in order.

        Deterministic: the same sample gives the same bytes (no timestamps, unlike ``np.savez``).
        """
        arrays = [(f.name, np.ascontiguousarray(getattr(self, f.name))) for f in _array_fields()]
        header = {
            "arrays": [[name, a.dtype.str, list(a.shape)] for name, a in arrays],
            "time": self.time,
            "iteration": self.iteration,
        }
        head = json.dumps(header, sort_keys=True).encode()
        return MAGIC + _LEN.pack(len(head)) + head + b"".join(a.tobytes() for _, a in arrays)

    @classmethod
    def from_bytes(cls, data: bytes) -> Sample:
        data = bytes(data)
        if not data.startswith(MAGIC):
            raise StateError(f"not a native DEM sample (expected the header {MAGIC!r}, got {data[: len(MAGIC)]!r})")
        (n_head,) = _LEN.unpack_from(data, len(MAGIC))
        start = len(MAGIC) + _LEN.size
        try:
            header = json.loads(data[start : start + n_head])
        except ValueError as exc:
            raise StateError(f"native DEM sample: unreadable header ({exc})") from exc
        offset = start + n_head
        values = {}
        for name, dtype, shape in header["arrays"]:
            dt = np.dtype(dtype)
            size = dt.itemsize * int(np.prod(shape, dtype=np.int64))
            if offset + size > len(data):
                raise StateError(f"native DEM sample: truncated at array {name!r}")
            values[name] = np.frombuffer(data, dtype=dt, count=size // dt.itemsize, offset=offset).reshape(shape).copy()
            offset += size
        if offset != len(data):
            raise StateError(f"native DEM sample: {len(data) - offset} trailing bytes")
        return cls(**values, time=float(header["time"]), iteration=int(header["iteration"]))


def _array_fields():
    return [f for f in dataclasses.fields(Sample) if f.name not in ("time", "iteration")]
