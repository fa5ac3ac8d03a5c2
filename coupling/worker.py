"""Entry point of a worker process: ``python3 -m coupling.worker WORKER READ_FD WRITE_FD``.

The worker talks over the two inherited pipe descriptors (stdout stays free for YADE's own
chatter) and serves pickled protocol messages until Shutdown or end of input.
"""

from __future__ import annotations

import logging
import sys
from multiprocessing.connection import Connection

from coupling.pools import _Duplex, serve


def main(argv: list[str]) -> None:
    if len(argv) != 3:
        raise SystemExit("usage: python3 -m coupling.worker WORKER READ_FD WRITE_FD")
    worker, read_fd, write_fd = (int(value) for value in argv)
    logging.basicConfig(level=logging.WARNING, format=f"worker {worker} %(levelname)s %(name)s: %(message)s")
    serve(worker, _Duplex(Connection(write_fd, readable=False), Connection(read_fd, writable=False)))


if __name__ == "__main__":
    main(sys.argv[1:])
