"""Worker pools behind one interface: in-process (tests, debugging), local worker processes, MPI ranks.

Gauss point ``g`` lives in worker ``g % n_workers`` for the whole run and its REV states stay
there. A call sends each worker the ids and increments of its points and waits for every reply;
all workers compute at the same time. Every REV run starts from a restored state (or from the
same state still live in one of the worker's YADE scenes, bitwise the same: yade_rev.live), so the
results do not depend on which worker ran what: 1 and N workers give bitwise-equal results.
The MPI pool (coupling.mpi, ranks 1..K-1 as workers) is imported only when asked for.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Protocol

import numpy as np

from coupling.errors import CouplingSettingsError, ProtocolError, WorkerDied, WorkerError
from coupling.faults import FAULT_ENV, injected_fault
from coupling.protocol import (
    MAX_LOG_RECORDS,
    Ack,
    Commit,
    Evaluate,
    EvaluateReply,
    ExportStates,
    Failure,
    Logged,
    Revert,
    Setup,
    Shutdown,
    StatesReply,
    check_version,
)
from coupling.store import GaussPointStore
from yade_rev import allocator

log = logging.getLogger(__name__)


def owner_of(gauss_points: np.ndarray, n_workers: int) -> np.ndarray:
    """Worker index owning each Gauss point (round robin: neighbours go to different workers)."""
    return np.asarray(gauss_points) % n_workers


class Pool(Protocol):
    """What DemMaterial needs from a pool; every method addresses all workers at once."""

    n_workers: int

    def setup(self, messages: list[Setup]) -> None: ...
    def evaluate(self, messages: list[Evaluate | None]) -> list[EvaluateReply | None]: ...
    def commit(self) -> None: ...
    def revert(self) -> None: ...
    def export_states(self) -> list[StatesReply]: ...
    def close(self) -> None: ...


def handle(store: GaussPointStore, message):
    """Carry out one message on a store and return the reply (shared by every pool)."""
    check_version(message)
    if isinstance(message, Evaluate):
        return store.evaluate(message)
    if isinstance(message, Setup):
        store.setup(message)
    elif isinstance(message, Commit):
        store.commit()
    elif isinstance(message, Revert):
        store.revert()
    elif isinstance(message, ExportStates):
        return store.export_states()
    else:
        raise ProtocolError(f"unknown message {type(message).__name__}")
    return Ack(store.worker)


def raise_failures(replies: list) -> None:
    """Raise WorkerError for the first Failure among ``replies`` (with the worker's traceback); a REV's
    own failure first (WorkerError.material: the driver turns it into a failed evaluation)."""
    failures = sorted((reply for reply in replies if isinstance(reply, Failure)), key=lambda f: not f.material)
    if failures:
        first = failures[0]
        raise WorkerError(
            first.worker, f"{first.error}\n--- worker traceback ---\n{first.traceback}", material=first.material
        )


class _Exchanging:
    """The Pool methods in terms of one primitive, ``_exchange``: a message (or None) per worker
    in, their replies out, in worker order."""

    n_workers: int

    def _exchange(self, messages: list) -> list:
        raise NotImplementedError

    def setup(self, messages: list[Setup]) -> None:
        # The first worker prepares (or loads) the shared sample alone, so the others find it cached.
        self._exchange([messages[0]] + [None] * (self.n_workers - 1))
        self._exchange([None, *messages[1:]])

    def evaluate(self, messages: list[Evaluate | None]) -> list[EvaluateReply | None]:
        return self._exchange(messages)

    def commit(self) -> None:
        self._exchange([Commit()] * self.n_workers)

    def revert(self) -> None:
        self._exchange([Revert()] * self.n_workers)

    def export_states(self) -> list[StatesReply]:
        return self._exchange([ExportStates()] * self.n_workers)


class InProcessPool(_Exchanging):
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


def _fault(worker: int) -> tuple[str, int] | None:
    """This worker's injected fault (action, evaluate count), read when it starts (coupling.faults)."""
    return injected_fault(str(worker))


class _LogCollector(logging.Handler):
    """Keeps a worker's log records (INFO and above) until its next reply takes them along (serve)."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.records: list[tuple[int, str, str]] = []
        self.dropped = 0

    def emit(self, record: logging.LogRecord) -> None:
        if len(self.records) >= MAX_LOG_RECORDS:  # counted, not kept: a flood stays out of memory too
            self.dropped += 1
            return
        message = record.getMessage()
        if record.exc_info:
            message += "\n" + logging.Formatter().formatException(record.exc_info)
        self.records.append((record.levelno, record.name, message))

    def take(self, reply):
        """``reply`` in a Logged envelope with the records kept since the last one (as is when none)."""
        if not self.records:
            return reply
        envelope = Logged(reply, tuple(self.records), dropped=self.dropped)
        self.records, self.dropped = [], 0
        return envelope


def delivered(worker: int, reply):
    """``reply`` out of its Logged envelope, once its worker's records are logged on this side under their
    own logger names, prefixed by the worker (so they reach the run log, coupling.run)."""
    if not isinstance(reply, Logged):
        return reply
    for level, name, message in reply.records:
        logging.getLogger(name).log(level, "worker %d: %s", worker, message)
    if reply.dropped:
        log.warning("worker %d: %d more log records of one call not forwarded", worker, reply.dropped)
    return reply.reply


def serve(worker: int, connection) -> None:
    """A worker's loop: a store, and one reply for every pickled message until Shutdown. The records this
    process logs at INFO and above travel with the replies (delivered)."""
    from yade_rev.errors import RevError

    collector = _LogCollector()
    root = logging.getLogger()
    root.addHandler(collector)
    if root.getEffectiveLevel() > logging.INFO:
        root.setLevel(logging.INFO)
    store = GaussPointStore(worker)
    fault, evaluations = _fault(worker), 0
    while True:
        try:
            message = connection.recv()
        except EOFError:
            return
        if isinstance(message, Shutdown):
            connection.send(Ack(worker))
            return
        try:
            if isinstance(message, Evaluate):
                evaluations += 1
                if fault is not None and fault[1] == evaluations:
                    if fault[0] == "kill":
                        os.kill(os.getpid(), signal.SIGKILL)
                    raise RevError(f"fault injected by {FAULT_ENV} at evaluation {evaluations}")
            reply = handle(store, message)
        except Exception as error:  # the FEM side raises it, with the worker's traceback
            text = f"{type(error).__name__}: {error}"
            reply = Failure(worker, text, traceback.format_exc(), material=isinstance(error, RevError))
        connection.send(collector.take(reply))


#: The coordinator's pid, given to each worker process, to catch a parent that died before the worker
#: asked to be signalled at its death (coupling.worker).
PARENT_ENV = "COUPLING_PARENT_PID"


class ProcessPool(_Exchanging):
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
