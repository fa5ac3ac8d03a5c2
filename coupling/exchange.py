"""The exchange every pool is built on: the Pool methods over one primitive, a worker's serving loop,
the replies' failures and log records, and the timing of each pool call.

A pool (coupling.pools' in-process and process pools, coupling.mpi's MPI pool) implements one method,
``_exchange``: a message (or None) per worker in, their replies out, in worker order. ``Exchanging`` makes
the Pool methods of it, and reports each call to its ``timing`` callback when one is set. A worker, a
process or an MPI rank, runs ``serve`` on its end of the line.
"""

from __future__ import annotations

import logging
import os
import signal
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

from coupling.errors import ProtocolError, WorkerError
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
from yade_rev.errors import RevError

log = logging.getLogger(__name__)

__all__ = [
    "Exchanging",
    "LogCollector",
    "PoolCall",
    "delivered",
    "handle",
    "raise_failures",
    "serve",
    "worker_fault",
]


@dataclass(frozen=True)
class PoolCall:
    """One pool call as the FEM process saw it: its name (setup, evaluate, commit, revert, export_states),
    its wall time here (s) and, for evaluate, each worker's own wall time (s), REV runs and DEM steps
    (tuples of n_workers; 0 for a worker asked nothing), from the CallStats of their replies."""

    name: str
    wall_time: float
    worker_wall: tuple[float, ...] = ()
    runs: tuple[int, ...] = ()
    dem_steps: tuple[int, ...] = ()

    @classmethod
    def of(cls, name: str, wall_time: float, replies: list) -> PoolCall:
        """The record of a call whose replies (one per worker, None for a worker asked nothing) are ``replies``."""
        if name != "evaluate":
            return cls(name, wall_time)
        stats = [reply.stats if isinstance(reply, EvaluateReply) else None for reply in replies]
        return cls(
            name,
            wall_time,
            tuple(0.0 if s is None else float(s.wall_time) for s in stats),
            tuple(0 if s is None else int(s.runs) for s in stats),
            tuple(0 if s is None else int(s.dem_steps) for s in stats),
        )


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


class Exchanging:
    """The Pool methods in terms of one primitive, ``_exchange``: a message (or None) per worker
    in, their replies out, in worker order.

    ``timing``: None, or a callable given a ``PoolCall`` after every call that returned (set it on a
    pool to see where a run's wall time goes: the workers' own time against the FEM process's).
    """

    n_workers: int
    timing: Callable[[PoolCall], None] | None = None

    def _exchange(self, messages: list) -> list:
        raise NotImplementedError

    def _call(self, name: str, *rounds: list) -> list:
        """The replies of the last of ``rounds`` (message lists, exchanged in turn), reported to ``timing``."""
        started = time.perf_counter()
        replies: list = []
        for messages in rounds:
            replies = self._exchange(messages)
        if self.timing is not None:
            self.timing(PoolCall.of(name, time.perf_counter() - started, replies))
        return replies

    def setup(self, messages: list[Setup]) -> None:
        # The first worker prepares (or loads) the shared sample alone, so the others find it cached.
        self._call("setup", [messages[0]] + [None] * (self.n_workers - 1), [None, *messages[1:]])

    def evaluate(self, messages: list[Evaluate | None]) -> list[EvaluateReply | None]:
        return self._call("evaluate", messages)

    def commit(self) -> None:
        self._call("commit", [Commit()] * self.n_workers)

    def revert(self) -> None:
        self._call("revert", [Revert()] * self.n_workers)

    def export_states(self) -> list[StatesReply]:
        return self._call("export_states", [ExportStates()] * self.n_workers)


def worker_fault(worker: int) -> tuple[str, int] | None:
    """This worker's injected fault (action, evaluate count), read when it starts (coupling.faults)."""
    return injected_fault(str(worker))


class LogCollector(logging.Handler):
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
    collector = LogCollector()
    root = logging.getLogger()
    root.addHandler(collector)
    if root.getEffectiveLevel() > logging.INFO:
        root.setLevel(logging.INFO)
    store = GaussPointStore(worker)
    fault, evaluations = worker_fault(worker), 0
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
