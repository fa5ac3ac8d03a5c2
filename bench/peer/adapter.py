"""The adapter to the peer: YADE's own FEMxDEM (Guo and Zhao), called from where Debian installs it.

The peer is ``msFEM2D.py`` and ``simDEM.py`` in ``<yade py>/yade/FEMxDEM`` (Debian's ``yade`` package)
with the escript FEM of ``python3-escript``. Nothing is copied and no installed file is edited; the
obstacles to calling it from a plain ``/usr/bin/python3`` are worked around here, one by one
(bench/peer/README.md lists them):

1. escript lives outside ``sys.path`` (``/usr/lib/python3-escript``) and its C++ libraries outside the
   loader's path: the peer runs in a child process started with :func:`escript_env`.
2. ``simDEM`` does ``from yadeimport import *`` after appending ``~/yade/bin`` to ``sys.path`` (the
   user is told to symlink the yade launcher there): :func:`load_peer` registers a ``yadeimport``
   module built from the ``yade`` module that ``yade_rev`` imports.
3. ``msFEM2D`` does ``from simDEM import *``, which needs the FEMxDEM folder on ``sys.path``: both
   modules are loaded from their files with importlib under their own names.
4. When escript lacks a direct solver, ``MultiScale()`` blocks on ``input("Press Enter...")``:
   the module's ``input`` is replaced by a function that logs a warning and returns.
5. ``usePert=True`` fails with a NameError in the workers (``getStressTensor`` and
   ``getTangentOperator`` are commented out of simDEM): :func:`make_multiscale` refuses it.
6. ``initLoad`` reads ``0.yade.gz`` from the working directory and, when it is missing, prints,
   sleeps 5 s and goes on with an empty scene: :func:`make_multiscale` checks the file first.

:class:`CountingPool` wraps the peer's multiprocessing Pool (through ``msFEM2D.get_pool``) to count
what the peer does not report: REV runs, the DEM steps of each (from YADE's iteration counter, not
from the peer's formula), and the time the workers spend in each of its functions.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import sys
import time
from pathlib import Path
from types import ModuleType

log = logging.getLogger(__name__)

ESCRIPT_ROOT = Path("/usr/lib/python3-escript")
PACKING_FILE = "0.yade.gz"


class PeerError(RuntimeError):
    """The peer cannot be set up or run as asked."""


def peer_dir() -> Path:
    """The installed FEMxDEM folder of the YADE that yade_rev uses."""
    import yade_rev

    base = Path(yade_rev.YADE_PATH) / "yade" if yade_rev.YADE_PATH else Path(yade_rev.yade().__file__).parent
    folder = base / "FEMxDEM"
    if not (folder / "msFEM2D.py").is_file() or not (folder / "simDEM.py").is_file():
        raise PeerError(f"{folder}: expected msFEM2D.py and simDEM.py (Debian's yade package ships them)")
    return folder


def escript_missing() -> str | None:
    """Why escript cannot be used here (None when it can)."""
    if not (ESCRIPT_ROOT / "esys" / "escript" / "__init__.py").is_file():
        return f"python3-escript is not installed (no {ESCRIPT_ROOT}/esys/escript): run `make bench-peer`"
    if not (ESCRIPT_ROOT / "lib" / "libescript.so").is_file():
        return f"python3-escript is incomplete (no {ESCRIPT_ROOT}/lib/libescript.so)"
    return None


def escript_env(base: dict | None = None) -> dict:
    """The environment of a child process that can import escript (obstacle 1), one thread per process."""
    env = dict(os.environ if base is None else base)

    def prepend(name: str, value: Path) -> None:
        env[name] = os.pathsep.join([str(value), *([env[name]] if env.get(name) else [])])

    prepend("PYTHONPATH", ESCRIPT_ROOT)
    prepend("LD_LIBRARY_PATH", ESCRIPT_ROOT / "lib")
    env["OMP_NUM_THREADS"] = "1"  # escript and YADE both use OpenMP; one thread each, as our workers
    return env


def _load_module(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before exec: the peer's own `from simDEM import *` finds it here
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def _install_yadeimport() -> None:
    """A ``yadeimport`` module with the names the yade launcher would give (obstacle 2)."""
    if "yadeimport" in sys.modules:
        return
    import yade_rev

    yade = yade_rev.yade()
    module = ModuleType("yadeimport", "yade's namespace for the peer's `from yadeimport import *` (bench.peer)")
    # yade's __all__ lists dunders too (__file__, __name__): they would overwrite simDEM's own.
    names = [n for n in (getattr(yade, "__all__", None) or dir(yade)) if not n.startswith("__")]
    for name in names:
        setattr(module, name, getattr(yade, name))
    module.utils = yade.utils
    module.Omega = yade.Omega
    module.__all__ = sorted({*names, "utils", "Omega"})
    sys.modules["yadeimport"] = module


def _no_prompt(prompt: str = "") -> str:
    log.warning("the peer asked %r (escript has no direct solver here); continuing without waiting", prompt)
    return ""


def load_peer() -> ModuleType:
    """Import the peer's msFEM2D from its installed file (needs escript: run under :func:`escript_env`)."""
    if "msFEM2D" in sys.modules:
        return sys.modules["msFEM2D"]
    reason = escript_missing()
    if reason:
        raise PeerError(reason)
    if importlib.util.find_spec("esys") is None:
        raise PeerError(
            f"esys.escript is not importable: start this process with bench.peer.adapter.escript_env() "
            f"(PYTHONPATH={ESCRIPT_ROOT}, LD_LIBRARY_PATH={ESCRIPT_ROOT / 'lib'})"
        )
    folder = peer_dir()
    _install_yadeimport()
    _load_module("simDEM", folder / "simDEM.py")
    ms = _load_module("msFEM2D", folder / "msFEM2D.py")
    ms.input = _no_prompt  # obstacle 4: its `from builtins import input` bound this module-level name
    ms.get_pool = _counting_get_pool
    return ms


# -- counting what the peer does ---------------------------------------------------------------------
def _timed_shear2D(param):
    """Worker side of a shear2D call: the peer's function, plus YADE's iteration count and the time."""
    import simDEM

    t0 = time.perf_counter()
    scene = simDEM.shear2D(param)
    return scene, int(simDEM.Omega().iter), time.perf_counter() - t0


def _timed_initLoad(gauss_id):
    import simDEM

    scene = simDEM.initLoad(gauss_id)
    return scene, int(simDEM.Omega().iter), 0.0


def _timed_call(args):
    """Worker side of any other mapped peer function (e.g. getStressAndTangent2D): its time."""
    name, item = args
    import simDEM

    t0 = time.perf_counter()
    out = getattr(simDEM, name)(item)
    return out, time.perf_counter() - t0


class CountingPool:
    """The peer's multiprocessing Pool, counting REV runs, DEM steps and worker time per peer function.

    The DEM steps of a shear2D run are YADE's iteration counter after the run minus that of the scene it
    started from; the scenes the peer passes in are always ones this pool returned (or loaded), so their
    counters are known. Only the last call's outputs and the current inputs are remembered: the peer
    itself holds those, so no scene is kept alive longer than by the peer.
    """

    def __init__(self, pool) -> None:
        self.pool = pool
        self.shear_calls = 0
        self.rev_runs = 0
        self.dem_steps = 0
        self.unknown_inputs = 0
        self.worker_time: dict[str, float] = {}
        self.map_time: dict[str, float] = {}
        self._iteration: dict[int, tuple[str, int]] = {}

    def _remember(self, scenes, iterations) -> None:
        for scene, it in zip(scenes, iterations, strict=True):
            self._iteration[id(scene)] = (scene, it)

    def map(self, func, iterable):
        items = list(iterable)
        name = getattr(func, "__name__", str(func))
        t0 = time.perf_counter()
        if name == "shear2D":
            replies = self.pool.map(_timed_shear2D, items)
            keep = {}
            for (scene_in, _strain), (_scene, it, _t) in zip(items, replies, strict=True):
                known = self._iteration.get(id(scene_in))
                if known is None or known[0] is not scene_in:
                    self.unknown_inputs += 1
                else:
                    self.dem_steps += it - known[1]
                    keep[id(scene_in)] = known
            self._iteration = keep
            self._remember([r[0] for r in replies], [r[1] for r in replies])
            self.shear_calls += 1
            self.rev_runs += len(items)
            out = [r[0] for r in replies]
            seconds = sum(r[2] for r in replies)
        elif name == "initLoad":
            replies = self.pool.map(_timed_initLoad, items)
            self._remember([r[0] for r in replies], [r[1] for r in replies])
            out, seconds = [r[0] for r in replies], 0.0
        else:
            replies = self.pool.map(_timed_call, [(name, item) for item in items])
            out, seconds = [r[0] for r in replies], sum(r[1] for r in replies)
        self.worker_time[name] = self.worker_time.get(name, 0.0) + seconds
        self.map_time[name] = self.map_time.get(name, 0.0) + time.perf_counter() - t0
        return out

    def snapshot(self) -> dict:
        return {
            "shear_calls": self.shear_calls,
            "rev_runs": self.rev_runs,
            "dem_steps": self.dem_steps,
            "unknown_inputs": self.unknown_inputs,
            "worker_time": dict(self.worker_time),
            "map_time": dict(self.map_time),
        }

    def close(self) -> None:
        self.pool.close()
        self.pool.join()


POOLS: list[CountingPool] = []


def _counting_get_pool(mpi=False, threads=1):
    if mpi or threads < 2:
        raise PeerError(
            f"the benchmark runs the peer with a multiprocessing Pool of >= 2 workers, got "
            f"mpi={mpi!r}, threads={threads!r}"
        )
    from multiprocessing import get_context

    # fork: the workers inherit the modules registered above (yadeimport, simDEM) and YADE's one thread.
    pool = CountingPool(get_context("fork").Pool(processes=threads))
    POOLS.append(pool)
    return pool


def make_multiscale(domain, n_gauss: int, workers: int, *, rtol: float = 1e-2, use_pert: bool = False):
    """The peer's ``MultiScale`` problem on ``domain`` with a counting pool; the packing is ./0.yade.gz.

    Returns (problem, pool).
    """
    if use_pert:
        raise PeerError(
            "usePert=True cannot run: simDEM's getStressTensor and getTangentOperator are commented "
            "out (NameError in the workers); the peer's working tangent is usePert=False"
        )
    if not Path(PACKING_FILE).is_file():
        raise PeerError(f"{Path(PACKING_FILE).resolve()}: missing; the peer would sleep 5 s and run an empty scene")
    ms = load_peer()
    before = len(POOLS)
    problem = ms.MultiScale(domain=domain, ng=n_gauss, np=workers, rtol=rtol, usePert=False, verbose=True)
    if len(POOLS) != before + 1:
        raise PeerError("the peer did not create its pool through msFEM2D.get_pool; cannot count its work")
    return problem, POOLS[-1]
