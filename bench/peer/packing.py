"""Our REV's reference sample written where the peer loads it: ``FOLDER/0.yade.gz``.

The peer's ``initLoad`` loads ``0.yade.gz`` at every Gauss point; ours restores the same prepared
reference state (``yade_rev.Rev(spec).reference``, cached by its spec key). Writing that state's scene
(``stringToScene`` of its payload, then ``Omega.save``) gives the peer the very same discs, contacts,
engines and time step, so both codes start from one packing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.peer.adapter import PACKING_FILE


def export_packing(spec, folder: Path, cache_dir: Path | None = None) -> dict:
    """Write ``folder/0.yade.gz`` from ``spec``'s prepared reference; returns what the peer needs to know.

    ``lz``: the cell depth (the peer's stresses are per volume, ours per length: ours = peer's * lz);
    ``cauchy``: the reference's 2D Cauchy stress (2, 2); ``n_discs``; ``iteration``: YADE's step counter.
    """
    import yade_rev
    from yade_rev import omega

    rev = yade_rev.Rev(spec, cache_dir=cache_dir)
    state = rev.reference
    rev.restore(state)
    O = omega()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / PACKING_FILE
    O.save(str(path))
    return {
        "path": str(path),
        "lz": float(O.cell.hSize[2, 2]),
        "cauchy": np.asarray(state.cauchy).tolist(),
        "n_discs": len(O.bodies),
        "iteration": int(O.iter),
        "dt": float(O.dt),
        "spec_key": spec.key(),
    }
