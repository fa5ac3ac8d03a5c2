"""``make_rev(spec, cache_dir)``: the REV handle of the engine ``spec.engine`` names.

"yade" gives :class:`yade_rev.Rev`; "native" gives :class:`yade_rev.native.rev.NativeRev`, whose
reference is YADE's prepared sample of the same spec (``engine="yade"``), imported as plain arrays
(:func:`yade_rev.export.sample_from_scene`) once and then cached under the native spec's key.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from yade_rev import export
from yade_rev.native.rev import NativeRev
from yade_rev.rev import Rev, default_cache_dir
from yade_rev.spec import RevSpec


def make_rev(spec: RevSpec, cache_dir: Path | str | None = None, *, coulomb: str = "elastic"):
    """A ``Rev`` or a ``NativeRev`` for ``spec`` (both have the interface coupling/store.py uses).

    ``coulomb``: the native engine's Coulomb bound (``yade_rev.native.COULOMB_LIMITS``); YADE ignores it.
    """
    if not isinstance(spec, RevSpec):
        raise TypeError(f"spec: expected a RevSpec, got {type(spec).__name__}")
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    if spec.engine == "yade":
        return Rev(spec, cache_dir=cache_dir)
    return NativeRev(spec, cache_dir, reference_source=lambda s: yade_reference_sample(s, cache_dir), coulomb=coulomb)


def yade_reference_sample(spec: RevSpec, cache_dir: Path | str | None = None):
    """YADE's consolidated sample of ``spec`` (prepared or loaded from the cache) as a native Sample."""
    rev = Rev(dataclasses.replace(spec, engine="yade"), cache_dir=cache_dir)
    rev.restore(rev.reference)
    return export.sample_from_scene()
