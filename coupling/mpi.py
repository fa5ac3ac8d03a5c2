"""The MPI pool (mpi4py + Open MPI): rank 0 runs the FEM, ranks 1..K-1 own the Gauss points.

Every rank starts the same program (``mpiexec -n K python3 -m cases run CASE --pool mpi``) and calls
:func:`start` first: on ranks 1..K-1 it serves protocol messages (coupling.exchange.serve on a
GaussPointStore) until Shutdown and returns False; on rank 0 it returns True, and
``MpiPool`` (``make_pool("mpi")``) talks to the others. Worker w is rank w + 1 and owns the Gauss
points ``owner_of`` gives it, as in a ProcessPool of K - 1 workers: same messages, same stores, so
the results are bitwise equal to that pool's. REV states stay on their rank; only the protocol's
small messages travel (states only for Setup when resuming and for checkpoints).

No receive waits for ever. Each rank sends its peers (rank 0 <-> every worker) a heartbeat every
``HEARTBEAT`` s from a thread, and every receive polls (``improbe``) and gives up on a peer silent for
``timeout`` s (``$COUPLING_MPI_TIMEOUT``, default 60): rank 0 raises WorkerError naming the rank (the
run file keeps its last checkpoint), a worker that lost rank 0 aborts the job. Open MPI itself stops
the whole job when a rank dies: SIGCONT at once, SIGTERM ``odls_base_sigkill_timeout`` s later (default
1, :data:`LOOPBACK_MCA` sets 10), then SIGKILL. Rank 0 turns that SIGTERM into the same WorkerError,
naming the rank whose heartbeats stopped, so run.h5 says "failed" with its last checkpoint.
(Open MPI's ``orte_enable_recovery`` would keep the job alive, but mpiexec then exits 0 whatever the
ranks return: not used.)

``mpi4py`` is imported only inside these functions: importing it initialises MPI.
"""

from __future__ import annotations

import atexit
import logging
import os
import signal
import sys
import threading
import time

import numpy as np

from coupling.errors import CouplingError, ProtocolError, WorkerError
from coupling.exchange import Exchanging, delivered, raise_failures, serve
from coupling.protocol import Ack, EvaluateReply, Shutdown
from yade_rev import allocator

log = logging.getLogger(__name__)

TAG_REQUEST, TAG_REPLY, TAG_HEARTBEAT = 11, 12, 13
TIMEOUT_ENV = "COUPLING_MPI_TIMEOUT"
DEFAULT_TIMEOUT = 60.0
HEARTBEAT = 1.0
#: Longest pause between two polls of a waiting receive (s): the latency added to an exchange.
MAX_PAUSE = 2e-3
#: Open MPI on one machine, loopback only (tests, benchmarks, a workstation); when a rank dies, the
#: others get SIGTERM 10 s later (not 1 s): time for rank 0 to name it and write the run file.
LOOPBACK_MCA = {
    "OMPI_MCA_btl": "self,vader",
    "OMPI_MCA_btl_vader_single_copy_mechanism": "none",
    "OMPI_MCA_oob_tcp_if_include": "lo",
    "OMPI_MCA_rmaps_base_oversubscribe": "1",
    "OMPI_MCA_odls_base_sigkill_timeout": "10",
}


def mpiexec_command(n_ranks: int, argv: list[str], python: str = sys.executable) -> list[str]:
    """``mpiexec -n n_ranks python argv...`` on this machine (oversubscribed; as root when we are root)."""
    as_root = ["--allow-run-as-root"] if os.geteuid() == 0 else []
    return ["mpiexec", *as_root, "--oversubscribe", "-n", str(n_ranks), python, *argv]


def loopback_env(base: dict | None = None) -> dict:
    """``base`` (default: os.environ) with Open MPI kept on loopback, one YADE thread per rank and the ranks'
    allocator (yade_rev.allocator: jemalloc unless ``$YADE_REV_ALLOCATOR`` says otherwise)."""
    return {**allocator.environment(base), **LOOPBACK_MCA, "OMP_NUM_THREADS": "1"}


class _Link:
    """This rank's end of the MPI world: one lock around every MPI call, heartbeats to and from ``peers``."""

    def __init__(self, comm, peers: list[int], timeout: float, heartbeat: float = HEARTBEAT):
        from mpi4py import MPI

        if MPI.Query_thread() < MPI.THREAD_SERIALIZED:
            raise CouplingError(f"MPI gave thread level {MPI.Query_thread()}, the heartbeat thread needs SERIALIZED")
        self._mpi = MPI
        self.comm, self.rank, self.peers = comm, comm.Get_rank(), list(peers)
        self.timeout, self.heartbeat = float(timeout), float(heartbeat)
        self._lock = threading.Lock()
        now = time.monotonic()
        self._seen = dict.fromkeys(self.peers, now)
        self._beats: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"mpi-heartbeat-{self.rank}", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat):
            with self._lock:
                self._drain()
                self._beats = [request for request in self._beats if not request.Test()]
                now = time.monotonic()
                for peer in self.peers:
                    if now - self._seen[peer] <= self.timeout:  # a lost peer gets no more
                        self._beats.append(self.comm.isend(None, dest=peer, tag=TAG_HEARTBEAT))

    def _drain(self) -> None:
        status = self._mpi.Status()
        while (message := self.comm.improbe(source=self._mpi.ANY_SOURCE, tag=TAG_HEARTBEAT, status=status)) is not None:
            message.recv()
            self._seen[status.Get_source()] = time.monotonic()

    def silence(self, peer: int) -> float:
        """Seconds since ``peer`` was last heard of."""
        return time.monotonic() - self._seen[peer]

    def send(self, obj, dest: int, tag: int):
        """Start sending ``obj`` (pickled) to ``dest``; returns the request (see :meth:`complete`)."""
        with self._lock:
            return self.comm.isend(obj, dest=dest, tag=tag)

    def complete(self, requests: list, dests: list[int], lost) -> None:
        """Wait until every send is done; ``lost(rank, silence)`` raises for a destination gone silent."""
        pause = 1e-5
        while True:
            with self._lock:
                done = [request.Test() for request in requests]
            if all(done):
                return
            self._check(dests, lost)
            time.sleep(pause)
            pause = min(2 * pause, MAX_PAUSE)

    def receive(self, tag: int, sources: set[int], lost) -> tuple[int, object]:
        """The next message with ``tag`` from one of ``sources``, as (source, object)."""
        status = self._mpi.Status()
        source = next(iter(sources)) if len(sources) == 1 else self._mpi.ANY_SOURCE
        pause = 1e-5
        while True:
            with self._lock:
                message = self.comm.improbe(source=source, tag=tag, status=status)
                if message is not None:
                    obj = message.recv()
                    self._seen[status.Get_source()] = time.monotonic()
                    return status.Get_source(), obj
            self._check(sources, lost)
            time.sleep(pause)
            pause = min(2 * pause, MAX_PAUSE)

    def _check(self, ranks, lost) -> None:
        for rank in ranks:
            if self.silence(rank) > self.timeout:
                lost(rank, self.silence(rank))

    def stop(self) -> None:
        """Stop the heartbeats (before MPI finalises)."""
        self._stop.set()
        self._thread.join(timeout=2 * self.heartbeat)
        with self._lock:
            self._drain()


class _World:
    """This process's place in the MPI world (one per process, as MPI itself)."""

    def __init__(self, timeout: float | None):
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
        self.rank, self.size = comm.Get_rank(), comm.Get_size()
        timeout = float(os.environ.get(TIMEOUT_ENV, DEFAULT_TIMEOUT)) if timeout is None else float(timeout)
        if not timeout > 0:
            raise CouplingError(f"MPI timeout {timeout!r}: expected a positive number of seconds")
        peers = list(range(1, self.size)) if self.rank == 0 else [0]
        self.link = _Link(comm, peers, timeout)
        self.pool: MpiPool | None = None
        self.released = False  # the workers got their Shutdown
        self.lost: set[int] = set()


_world: _World | None = None


def start(timeout: float | None = None) -> bool:
    """Join the MPI world; call it first thing on every rank. On rank 0: True (run the FEM, then make the
    pool with ``make_pool("mpi")``); on ranks 1..K-1: serve Gauss points until rank 0 shuts the pool,
    then False. A worker that loses rank 0 aborts the whole job (MPI_Abort)."""
    global _world
    if _world is None:
        _world = _World(timeout)
        if _world.rank == 0:
            atexit.register(_release_at_exit)
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGTERM, _on_sigterm)
    world = _world
    if world.rank == 0:
        if world.size < 2:
            raise CouplingError("the MPI pool needs at least 2 ranks (mpiexec -n K, K >= 2), got 1")
        return True
    os.environ["OMP_NUM_THREADS"] = "1"  # one YADE thread per rank, before YADE is first imported
    worker = world.rank - 1
    log.info("MPI rank %d (pid %d) serves as worker %d of %d", world.rank, os.getpid(), worker, world.size - 1)
    if allocator.requested() == "jemalloc" and not os.environ.get("LD_PRELOAD") and allocator.jemalloc_library():
        log.warning(
            "MPI rank %d runs on the system allocator, whose churned heap slows a long run's DEM steps: launch "
            "with mpiexec -x LD_PRELOAD=%s (yade_rev.allocator)", world.rank, allocator.jemalloc_library(),
        )  # fmt: skip
    try:
        serve(worker, _RankConnection(world.link))
    except BaseException as error:  # lost rank 0, or an MPI error: never leave the job hanging
        log.error("MPI rank %d: %s; aborting the MPI job", world.rank, error)
        world.link.comm.Abort(1)
    world.link.stop()
    return False


class _RankConnection:
    """A worker rank's line to rank 0, as a send/recv object for coupling.exchange.serve."""

    def __init__(self, link: _Link):
        self._link = link

    def _lost(self, rank: int, silence: float) -> None:
        raise CouplingError(
            f"rank {rank} (the FEM) silent for {silence:.0f} s (timeout {self._link.timeout:g} s): it died or hangs"
        )

    def recv(self):
        return self._link.receive(TAG_REQUEST, {0}, self._lost)[1]

    def send(self, reply) -> None:
        self._link.complete([self._link.send(reply, 0, TAG_REPLY)], [0], self._lost)


class MpiPool(Exchanging):
    """Worker ranks 1..K-1 of this mpiexec launch (this process is rank 0); one pool per launch.

    n_workers: if given, must equal K - 1. Logs each evaluate's wall time and every rank's busy
    (inside its store) and idle (waiting) time, and their sums at close.
    """

    kind = "mpi"

    def __init__(self, n_workers: int | None = None, threads: int = 1, timeout: float | None = None):
        if (_world is None or _world.rank != 0) and not start(timeout):
            raise CouplingError(
                f"MPI rank {_world.rank} served as a worker: only rank 0 makes an MpiPool "
                "(call coupling.mpi.start() first on every rank)"
            )
        world = _world
        if world.pool is not None or world.released:
            raise CouplingError("this MPI launch already made its pool (one MpiPool per mpiexec launch)")
        if threads != 1:
            raise CouplingError(f"MPI workers run one YADE thread per rank, got threads={threads}")
        if n_workers is not None and n_workers != world.size - 1:
            raise CouplingError(
                f"pool.workers = {n_workers} but mpiexec started {world.size} ranks ({world.size - 1} workers)"
            )
        self._world, self._link = world, world.link
        self.n_workers = world.size - 1
        self.busy = np.zeros(self.n_workers)
        self.idle = np.zeros(self.n_workers)
        self.evaluations = 0
        world.pool = self

    def _lost(self, rank: int, silence: float) -> None:
        self._world.lost.add(rank)
        raise WorkerError(
            rank - 1,
            f"MPI rank {rank} silent for {silence:.0f} s (heartbeat every {self._link.heartbeat:g} s, "
            f"timeout {self._link.timeout:g} s): the rank died or hangs",
        )

    def _exchange(self, messages: list) -> list:
        if len(messages) != self.n_workers:
            raise ProtocolError(f"{len(messages)} messages for {self.n_workers} MPI workers")
        if self._world.released:
            raise CouplingError("the MPI pool is closed: its worker ranks were shut down")
        ranks = [worker + 1 for worker, message in enumerate(messages) if message is not None]
        requests = [self._link.send(messages[rank - 1], rank, TAG_REQUEST) for rank in ranks]
        replies: list = [None] * self.n_workers
        pending = set(ranks)
        while pending:
            source, reply = self._link.receive(TAG_REPLY, pending, self._lost)
            if source not in pending:
                raise ProtocolError(f"a reply from MPI rank {source}, which was asked nothing")
            replies[source - 1] = delivered(source - 1, reply)
            pending.discard(source)
        self._link.complete(requests, ranks, self._lost)
        raise_failures(replies)
        return replies

    def evaluate(self, messages):
        started = time.perf_counter()
        replies = self._call("evaluate", messages)
        wall = time.perf_counter() - started
        busy = np.array([reply.stats.wall_time if isinstance(reply, EvaluateReply) else 0.0 for reply in replies])
        idle = np.maximum(wall - busy, 0.0)
        self.busy += busy
        self.idle += idle
        self.evaluations += 1
        # balance: mean over max busy time (100 % when every rank works as long as the slowest)
        balance = f"{100.0 * busy.mean() / busy.max():.0f} %" if busy.max() > 1e-3 else "-"
        log.info(
            "MPI evaluate %d: %.3f s, busy/idle s by rank %s, balance %s",
            self.evaluations,
            wall,
            " ".join(f"{w + 1}:{b:.3f}/{i:.3f}" for w, (b, i) in enumerate(zip(busy, idle, strict=True))),
            balance,
        )
        return replies

    def close(self) -> None:
        """Shut the worker ranks down (they leave their serve loop); the launch then ends."""
        world = self._world
        if world.released:
            return
        log.info(
            "MPI pool: %d evaluations; busy/idle s by rank %s",
            self.evaluations,
            " ".join(f"{w + 1}:{b:.1f}/{i:.1f}" for w, (b, i) in enumerate(zip(self.busy, self.idle, strict=True))),
        )
        _release(world)


def _release(world: _World) -> None:
    """Send Shutdown to every live worker rank and wait (bounded) for its Ack."""
    world.released = True
    live = [rank for rank in range(1, world.size) if rank not in world.lost]
    link = world.link

    def lost(rank: int, silence: float) -> None:
        world.lost.add(rank)
        raise WorkerError(rank - 1, f"MPI rank {rank} did not acknowledge Shutdown ({silence:.0f} s silent)")

    try:
        requests = [link.send(Shutdown(), rank, TAG_REQUEST) for rank in live]
        # After a lost rank the job is aborted anyway: no waiting for ranks still busy with a call.
        pending = set() if world.lost else set(live)
        while pending:
            source, reply = link.receive(TAG_REPLY, pending, lost)
            if isinstance(reply, Ack):
                pending.discard(source)
        if not world.lost:
            link.complete(requests, live, lost)
    except WorkerError as error:
        log.error("%s", error)
    link.stop()


def _release_at_exit() -> None:
    """Rank 0 leaving: release the workers if no pool did (an error before or during the run); end the
    job if a rank was lost."""
    world = _world
    if world is None:
        return
    if not world.released:
        _release(world)
    if world.lost:
        # Leave without MPI_Finalize (it would wait for the lost rank): mpiexec then ends the job, non-zero.
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(1)


def _on_sigterm(signum, frame) -> None:
    """Rank 0 told to stop (mpiexec stopping the job after a rank died, or a scheduler): raise in the
    main thread, so the run writes its failure (and keeps its checkpoint), naming the silent rank."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process at once
    world = _world
    silent = {rank: world.link.silence(rank) for rank in range(1, world.size)}
    lost = [rank for rank, silence in silent.items() if silence > 3 * world.link.heartbeat]
    if lost:
        world.lost.update(lost)
        raise WorkerError(
            lost[0] - 1,
            f"MPI rank {lost[0]} silent for {silent[lost[0]]:.0f} s and mpiexec stops the job (SIGTERM): the rank died",
        )
    raise CouplingError("rank 0 got SIGTERM: mpiexec or a scheduler stops the job (every worker rank was alive)")
