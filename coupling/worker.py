"""Entry point of a worker process: ``python3 -m coupling.worker WORKER READ_FD WRITE_FD``.

The worker talks over the two inherited pipe descriptors (stdout stays free for YADE's own
chatter) and serves pickled protocol messages until Shutdown or end of input.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from multiprocessing.connection import Connection

from coupling.pools import PARENT_ENV, _Duplex, serve

#: prctl option: a signal the kernel sends this process when its parent dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """On Linux, ask for SIGTERM when the coordinator dies (killed by yade-batch, a scheduler, a user):
    otherwise an orphan keeps running its REV, for minutes, until it next reads its closed pipe."""
    # A signal blocked or ignored in the shell that started the run is so in every child: SIGTERM must reach this one.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGTERM])
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the pipe's end of input still stops the worker
        return
    parent = os.environ.get(PARENT_ENV)
    if parent is not None and os.getppid() != int(parent):
        raise SystemExit(f"coupling.worker: the coordinator (pid {parent}) is gone")


def main(argv: list[str]) -> None:
    if len(argv) != 3:
        raise SystemExit("usage: python3 -m coupling.worker WORKER READ_FD WRITE_FD")
    worker, read_fd, write_fd = (int(value) for value in argv)
    _die_with_parent()
    # Ctrl-C reaches the whole process group: the coordinator decides (it stops after the current step).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # No handler of its own: serve sends the records with the replies, into the run log (coupling.pools).
    serve(worker, _Duplex(Connection(write_fd, readable=False), Connection(read_fd, writable=False)))


if __name__ == "__main__":
    main(sys.argv[1:])
