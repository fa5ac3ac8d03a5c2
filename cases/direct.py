"""Direct-DEM references: the element test's loading path on one periodic REV, in YADE alone.

The path kinds (``[direct] path``) are those of ``yade_rev.direct.run_path``: ``oedometer``
(F = diag(1, 1 - eps)), ``drained`` (axial strain imposed, lateral stress held at
``lateral_stress * sigma0`` by a stress servo), ``undrained`` (isochoric, det F = 1); with
``[direct] shear = "stress"`` (default) sigma_xy is held at 0 as on the specimen's shear-free
boundaries, with ``"strain"`` F_xy = 0 instead; ``[direct] relax = true`` relaxes the sample before
every record (the twin of a run whose REVs relax after every step).
The result goes to ``direct.h5`` in the run folder (the report adds ``direct-relaxed.h5``, the relaxed
twin): per record the axial strain, F (n, 2, 2) and the Cauchy stress (n, 2, 2), record 0 being the
consolidated reference.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

import yade_rev
from cases.config import CaseConfig
from yade_rev import direct as yade_direct

logger = logging.getLogger(__name__)
FILE = "direct.h5"
#: The relaxed twin of a homogeneous run (``direct.relax = true``), written beside its direct.h5 by the report.
TWIN_FILE = "direct-relaxed.h5"


def run(case: CaseConfig, cache_dir: Path | None = None) -> dict:
    """Run the case's direct-DEM path; returns the arrays and the run's figures (wall time, REV runs)."""
    spec = case.rev_spec
    t0 = time.perf_counter()
    rev = yade_rev.Rev(spec, cache_dir=cache_dir)
    lateral = case.direct.lateral_stress * case.sigma0 if case.direct.path == "drained" else None
    kwargs = {"lateral_stress": lateral} if lateral is not None else {}
    strain = case.direct.axial_strain if case.direct.axial_strain is not None else case.loading.axial_strain
    logger.info(
        "direct DEM: %s path to axial strain %g in %d records, %d discs",
        case.direct.path,
        strain,
        case.direct.n_records,
        spec.n_discs,
    )
    result = yade_direct.run_path(
        rev,
        case.direct.path,
        strain,
        case.direct.n_records,
        shear=case.direct.shear,
        relax=case.direct.relax,
        **kwargs,
    )
    wall = time.perf_counter() - t0
    out = {
        "axial_strain": np.asarray(result.axial_strain, dtype=float),
        "F": np.asarray(result.F, dtype=float),
        "cauchy": np.asarray(result.cauchy, dtype=float),
        "wall_time": wall,
        "path": case.direct.path,
        "n_discs": spec.n_discs,
        "dem_steps": np.asarray(result.dem_steps),
    }
    logger.info("direct DEM done in %.1f s", wall)
    return out


def save(data: dict, folder: Path, file: str = FILE) -> Path:
    """Write ``folder/file`` (direct.h5 by default) atomically: a temporary name, then rename."""
    import h5py  # here, not at the top: only writing the file needs it, and it is slow to import

    path = Path(folder) / file
    tmp = path.with_suffix(".h5.tmp")
    with h5py.File(tmp, "w") as h5:
        for key, value in data.items():
            if isinstance(value, np.ndarray):
                h5.create_dataset(key, data=value)
            else:
                h5.attrs[key] = value
    tmp.replace(path)
    return path
