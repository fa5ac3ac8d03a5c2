"""Worker pools behind one interface: in-process (tests, debugging), local worker processes, MPI ranks.

Gauss point ``g`` lives in worker ``g % n_workers`` for the whole run and its REV states stay
there. A call sends each worker the ids and increments of its points and waits for every reply;
all workers compute at the same time. Every REV run starts from a restored state (or from the
same state still live in one of the worker's YADE scenes, bitwise the same: yade_rev.live), so the
results do not depend on which worker ran what: 1 and N workers give bitwise-equal results.
The MPI pool (coupling.mpi, ranks 1..K-1 as workers) is imported only when asked for (importing mpi4py
initialises MPI). Every pool builds on coupling.exchange (the Pool methods over one exchange, a worker's
loop, the timing of each call: ``pool.timing = callback``).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Protocol

import numpy as np

from coupling.errors import CouplingSettingsError, WorkerDied
from coupling.exchange import Exchanging, delivered, handle, raise_failures, serve
from coupling.faults import FAULT_ENV
from coupling.protocol import Evaluate, EvaluateReply, Setup, Shutdown, StatesReply
from coupling.store import GaussPointStore
from yade_rev import allocator

log = logging.getLogger(__name__)

# serve: the loop a worker process runs (coupling.worker starts it on its pipes).
__all__ = ["PARENT_ENV", "InProcessPool", "Pool", "ProcessPool", "make_pool", "owner_of", "points_by_worker", "serve"]


def owner_of(gauss_points: np.ndarray, n_workers: int) -> np.ndarray:
    """Worker index owning each Gauss point (round robin: neighbours go to different workers)."""
    return np.asarray(gauss_points) % n_workers


def points_by_worker(n_points: int, n_workers: int) -> list[np.ndarray]:
    """The Gauss points (indices, ascending) each worker owns, by worker (``owner_of``)."""
    owner = owner_of(np.arange(n_points), n_workers)
    return [np.flatnonzero(owner == worker) for worker in range(n_workers)]


class Pool(Protocol):
    """What DemMaterial needs from a pool; every method addresses all workers at once."""

    n_workers: int

    def setup(self, messages: list[Setup]) -> None: ...
    def evaluate(self, messages: list[Evaluate | None]) -> list[EvaluateReply | None]: ...
    def commit(self) -> None: ...
    def revert(self) -> None: ...
    def export_states(self) -> list[StatesReply]: ...
    def close(self) -> None: ...


class InProcessPool(Exchanging):
    """Workers as plain objects in this process, one after the other (tests and debugging)."""

    kind = "inprocess"

    def __init__(self, n_workers: int = 1):
        if n_workers < 1:
            raise CouplingSettingsError(f"n_workers must be >= 1, got {n_workers}")
        self.n_workers = n_workers
        self._stores = [GaussPointStore(worker) for worker in range(n_workers)]

    def _exchange(self, messages: list) -> list:
        return [None if m is None else handle(store, m) for store, m in zip(self._stores, messages, strict=True)]

    def close(self) -> None:
        self._stores = []


#: The coordinator's pid, given to each worker process, to catch a parent that died before the worker
#: asked to be signalled at its death (coupling.worker).
PARENT_ENV = "COUPLING_PARENT_PID"


class ProcessPool(Exchanging):
    """Local worker processes, each a fresh ``python3 -m coupling.worker`` with one YADE thread.

    Workers are plain subprocesses talking over a pair of pipes (not multiprocessing's spawn,
    which re-runs the parent's main script: wrong under the yade launcher and yade-batch).
    """

    kind = "process"

    def __init__(self, n_workers: int | None = None, threads: int = 1):
        n_workers = n_workers or os.cpu_count() or 1
        if n_workers < 1:
            raise CouplingSettingsError(f"n_workers must be >= 1, got {n_workers}")
        self.n_workers = n_workers
        self._root = str(Path(__file__).resolve().parents[1])
        self._env = {
            **allocator.environment(),  # jemalloc: a churned glibc heap slows the DEM step (yade_rev.allocator)
            "OMP_NUM_THREADS": str(threads),
            "YADE_REV_THREADS": str(threads),
            "PYTHONPATH": os.pathsep.join(filter(None, [self._root, os.environ.get("PYTHONPATH")])),
            PARENT_ENV: str(os.getpid()),  # the worker dies with its coordinator (coupling.worker)
        }
        started = [self._start(worker, self._env) for worker in range(n_workers)]
        self._connections: list = [connection for connection, _ in started]
        self._processes: list[subprocess.Popen] = [process for _, process in started]

    def _start(self, worker: int, env: dict) -> tuple[_Duplex, subprocess.Popen]:
        to_worker_r, to_worker_w = os.pipe()
        from_worker_r, from_worker_w = os.pipe()
        process = subprocess.Popen(
            [sys.executable, "-m", "coupling.worker", str(worker), str(to_worker_r), str(from_worker_w)],
            pass_fds=(to_worker_r, from_worker_w),
            env=env,
            stdout=subprocess.DEVNULL,
            cwd=self._root,
        )
        os.close(to_worker_r)
        os.close(from_worker_w)
        return _Duplex(Connection(to_worker_w, readable=False), Connection(from_worker_r, writable=False)), process

    @property
    def worker_pids(self) -> list[int]:
        """The process ids of the workers, by worker index (to watch them: memory, allocator, lifetime)."""
        return [process.pid for process in self._processes]

    def replace(self, worker: int) -> None:
        """Start a fresh process for ``worker`` (a dead one; a live one is killed): it holds no state until
        the caller sends it a Setup. It never inherits an injected fault (FAULT_ENV)."""
        process = self._processes[worker]
        if process.poll() is None:
            process.kill()
        process.wait()
        self._connections[worker].close()
        env = {name: value for name, value in self._env.items() if name != FAULT_ENV}
        self._connections[worker], self._processes[worker] = self._start(worker, env)

    def _exchange(self, messages: list) -> list:
        dead: dict[int, str] = {}
        for worker, (connection, message) in enumerate(zip(self._connections, messages, strict=True)):
            if message is not None:
                try:
                    connection.send(message)
                except (BrokenPipeError, OSError):
                    dead[worker] = f"died (exit code {self._processes[worker].poll()})"
        replies = []
        for worker, (connection, message) in enumerate(zip(self._connections, messages, strict=True)):
            if message is None or worker in dead:
                replies.append(None)
                continue
            try:
                replies.append(delivered(worker, connection.recv()))
            except EOFError:
                dead[worker] = f"died (exit code {self._processes[worker].wait()})"
                replies.append(None)
        if dead:
            # Every live worker's reply was read: the pool is consistent, the dead ones can be replaced.
            worker = min(dead)
            raise WorkerDied(worker, dead[worker], replies)
        raise_failures(replies)
        return replies

    def close(self) -> None:
        for connection, process in zip(self._connections, self._processes, strict=True):
            if process.poll() is None:
                try:
                    connection.send(Shutdown())
                    connection.recv()
                except (BrokenPipeError, EOFError, OSError):
                    pass
            connection.close()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self._connections, self._processes = [], []

    def __del__(self):
        if getattr(self, "_processes", None):
            self.close()


class _Duplex:
    """Two one-way connections (to and from a worker) as one send/recv object."""

    def __init__(self, outgoing: Connection, incoming: Connection):
        self._outgoing, self._incoming = outgoing, incoming

    def send(self, message) -> None:
        self._outgoing.send(message)

    def recv(self):
        return self._incoming.recv()

    def close(self) -> None:
        self._outgoing.close()
        self._incoming.close()


def make_pool(kind: str = "process", workers: int | None = None, threads: int = 1) -> Pool:
    """A pool by name: "process" (default, one worker per core unless told), "inprocess", or "mpi"
    (this process is rank 0 of an mpiexec launch; ranks 1..K-1 are the workers, see coupling.mpi)."""
    if kind == "process":
        return ProcessPool(workers, threads=threads)
    if kind == "inprocess":
        return InProcessPool(workers or 1)
    if kind == "mpi":
        from coupling.mpi import MpiPool  # imports mpi4py, which initialises MPI: only when asked

        return MpiPool(workers, threads=threads)
    raise CouplingSettingsError(f"unknown pool kind {kind!r}, expected 'process', 'inprocess' or 'mpi'")
