"""The memory allocator of the processes that run REVs: jemalloc, preloaded, unless told otherwise.

A Gauss-point worker restores, runs and saves thousands of YADE scenes; every restore allocates a scene's
bodies, states and contacts afresh, and under glibc's malloc they land, after a while, scattered through a
churned heap. The DEM step then slows down: a 400-disc REV stepping at 229 us a step in a fresh process
stepped at 458 us after 1500 restore-run-save cycles in one process, as the benchmark's workers did (their cost
per DEM step grew from 250 to 400-460 us over a rough-platen run), while that run's late states restored into
a fresh process stepped at 194-250 us. With jemalloc preloaded the same cycles stay at 219-300 us, with no trend.
Results are bitwise the same: the allocator changes where YADE's objects live, not what it computes
(tests/coupling/test_allocator.py; the quick rough case's run file, compared on both).

A preload must be in a process's environment when it starts (loading a malloc into a running process
would free glibc's blocks with jemalloc's ``free``): so this applies to the processes the project
starts, the local pool's workers and MPI ranks started with ``coupling.mpi.loopback_env()``, through
:func:`environment`. A process started by the user (the FEM process of an in-process pool, a direct DEM) keeps its own;
``LD_PRELOAD=libjemalloc.so.2`` in front of the command gives it the same.

``$YADE_REV_ALLOCATOR``: ``jemalloc`` (default; Debian's ``libjemalloc2``, which ``make deps`` installs)
or ``system`` (glibc's malloc). An ``LD_PRELOAD`` already set is the user's choice and is left alone.
"""

from __future__ import annotations

import ctypes.util
import functools
import logging
import os
from collections.abc import Mapping

from yade_rev.errors import SpecError

log = logging.getLogger(__name__)

ENV_ALLOCATOR = "YADE_REV_ALLOCATOR"
ALLOCATORS = ("jemalloc", "system")
DEFAULT_ALLOCATOR = "jemalloc"


def requested(env: Mapping[str, str] | None = None) -> str:
    """The allocator ``$YADE_REV_ALLOCATOR`` asks for (in ``env``, default os.environ), checked."""
    value = (os.environ if env is None else env).get(ENV_ALLOCATOR, DEFAULT_ALLOCATOR)
    if value not in ALLOCATORS:
        raise SpecError(f"${ENV_ALLOCATOR} = {value!r}: expected one of {', '.join(ALLOCATORS)}")
    return value


@functools.cache
def jemalloc_library() -> str | None:
    """The soname of the installed jemalloc (``libjemalloc.so.2`` on Debian), None when it is missing.

    Found through the linker's cache, never loaded here (a malloc loaded late must not run in this process)."""
    return ctypes.util.find_library("jemalloc")


def environment(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default os.environ) for a process that runs REVs: with jemalloc in ``LD_PRELOAD`` when
    ``$YADE_REV_ALLOCATOR`` asks for it (the default) and no preload is set already."""
    result = dict(os.environ if env is None else env)
    if requested(result) != "jemalloc" or result.get("LD_PRELOAD"):
        return result
    library = jemalloc_library()
    if library is None:
        log.warning(
            "jemalloc is not installed (Debian's libjemalloc2; make deps installs it): the REV workers use "
            "the system allocator, whose churned heap slows the DEM step of a long run (up to 2x at 400 discs)"
        )
        return result
    result["LD_PRELOAD"] = library
    return result


def in_use(pid: int | None = None) -> str:
    """The allocator process ``pid`` (default this one) runs with: "jemalloc" when it has the library
    mapped, else "system" (Linux: /proc/PID/maps)."""
    with open(f"/proc/{pid or os.getpid()}/maps") as maps:
        return "jemalloc" if "libjemalloc" in maps.read() else "system"
