"""The one place that finds YADE's Python package and imports it.

Debian's ``yade`` package installs its Python library under
``/usr/lib/<triplet>/yade-<flavour>/py`` and leaves a dangling symlink in dist-packages, so a
plain ``import yade`` fails under ``/usr/bin/python3``.  This module locates the library
(``YADE_PY_PATH`` overrides the search), puts it on ``sys.path`` and imports it lazily, after
fixing the number of OpenMP threads (``O.numThreads`` is read-only once YADE is loaded).

Under the ``yade`` launcher and ``yade-batch`` the module is already imported: it is reused.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from yade_rev.errors import ThreadsError, YadeNotFoundError

ENV_PATH = "YADE_PY_PATH"
ENV_THREADS = "YADE_REV_THREADS"
_PATTERNS = (
    "/usr/lib/x86_64-linux-gnu/yade-double/py",
    "/usr/lib/*-linux-gnu*/yade-double/py",
    "/usr/lib/*-linux-gnu*/yade*/py",
    "/usr/lib/yade*/py",
    "/usr/local/lib/yade*/py",
)


def _candidates() -> list[Path]:
    override = os.environ.get(ENV_PATH)
    if override:
        return [Path(override)]
    found: list[Path] = []
    for pattern in _PATTERNS:
        for hit in sorted(glob.glob(pattern)):
            path = Path(hit)
            if path not in found:
                found.append(path)
    return found


def find_yade_path() -> Path | None:
    """Return the folder holding YADE's ``yade`` Python package, or None when YADE runs us."""
    if "yade" in sys.modules and hasattr(sys.modules["yade"], "Omega"):
        return None
    searched = [*_candidates()]
    for folder in searched:
        if (folder / "yade" / "__init__.py").is_file():
            return folder
    where = ", ".join(str(p) for p in searched) or "(no candidate folder exists)"
    source = f"${ENV_PATH}={os.environ[ENV_PATH]}" if os.environ.get(ENV_PATH) else "the default locations"
    raise YadeNotFoundError(
        f"YADE's Python library was not found: searched {source}: {where} "
        f"(for a yade/__init__.py). Fix: run `make deps` (it installs Debian's `yade` 2023.02a with "
        f"apt-get), or set {ENV_PATH} to the folder that contains yade/__init__.py."
    )


YADE_PATH = find_yade_path()
_threads_requested: int | None = None


def set_threads(threads: int) -> None:
    """Choose the number of YADE (OpenMP) threads for this process; only before YADE is loaded.

    One thread per process is the default: parallelism comes from many REVs in many processes,
    and with one thread YADE is bitwise deterministic.
    """
    global _threads_requested
    if not isinstance(threads, int) or threads < 1:
        raise ThreadsError(f"threads must be a positive int, got {threads!r}")
    if "yade" in sys.modules and yade_threads() != threads:
        raise ThreadsError(
            f"YADE is already loaded with {yade_threads()} thread(s); cannot switch to {threads}: "
            f"call set_threads before the first REV is built, or set {ENV_THREADS}"
        )
    _threads_requested = threads


#: The BLAS libraries whose OpenBLAS thread count ``limit_blas_threads`` sets (numpy's, through Debian's alternatives).
_BLAS_LIBRARIES = ("libblas.so.3", "libopenblas.so.0")


def limit_blas_threads(threads: int = 1) -> bool:
    """Run this process's OpenBLAS (numpy and scipy's linear algebra) on ``threads`` threads, and its children too.

    Measured here (Debian's openblas-pthread, 2 cores busy with REV workers): ``np.linalg.inv`` of one 2 x 2
    matrix took 3.8 ms with OpenBLAS's default of one thread per core, 2.4 us with one, so every REV run
    (a few such calls) paid tens of ms unless OMP_NUM_THREADS=1 was in the environment (the Makefile sets
    it, a plain ``python3 -m cases run`` did not). Returns whether an OpenBLAS was found.
    """
    os.environ["OPENBLAS_NUM_THREADS"] = str(threads)  # read by the children's OpenBLAS when it loads
    for name in _BLAS_LIBRARIES:
        try:
            setter = getattr(ctypes.CDLL(name), "openblas_set_num_threads", None)
        except OSError:
            continue
        if setter is not None:
            setter(threads)
            return True
    return False


def yade() -> ModuleType:
    """Import YADE (once per process) and return the ``yade`` module."""
    if "yade" in sys.modules and hasattr(sys.modules["yade"], "Omega"):
        return sys.modules["yade"]
    threads = _threads_requested or int(os.environ.get(ENV_THREADS, "1"))
    # OpenMP reads this once, when its runtime starts...
    os.environ["OMP_NUM_THREADS"] = str(threads)
    # ...which a library imported earlier may have done with one thread per core (matplotlib.pyplot does:
    # measured, the CLI's direct DEM then ran on 2 threads, 3-10x slower on a busy 2-core machine and
    # not bitwise reproducible): set the running runtime's default too.
    try:
        ctypes.CDLL("libgomp.so.1").omp_set_num_threads(threads)
    except OSError:  # no GNU OpenMP runtime: YADE's own load reads the variable
        pass
    limit_blas_threads(threads)
    if YADE_PATH is not None and str(YADE_PATH) not in sys.path:
        sys.path.insert(0, str(YADE_PATH))
    import yade as yade_module  # here, not at the top: loading YADE is slow and starts OpenMP

    return yade_module


def omega() -> Any:
    """YADE's ``Omega``: the process's one simulation and its live scene (YADE is imported on first use)."""
    return yade().Omega()


def yade_threads() -> int:
    """Number of threads the loaded YADE uses."""
    return int(omega().numThreads)
