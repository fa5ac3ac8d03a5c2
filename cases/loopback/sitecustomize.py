"""Keep every listening socket of yade-batch and its jobs on the loopback interface.

yade-batch serves an HTTP summary (9080+), and each job a Python prompt (9000+) and XML-RPC
(21000+), all bound to every interface ('' or 0.0.0.0) with no option to change it.
``cases.batch`` puts this folder first on PYTHONPATH when it starts yade-batch: Python then
imports this module at start-up in yade-batch and in every job, and ``socket.socket.bind``
rebinds the wildcard addresses to 127.0.0.1 (IPv4) or ::1 (IPv6).  Any other address is left
alone.  Debian's own sitecustomize (the apport hook) is chained afterwards, so nothing is lost.
"""

import os
import socket
import sys

_WILDCARDS = {"", "0.0.0.0", "::", "<broadcast>"}
_original_bind = socket.socket.bind


def _loopback_bind(self, address):
    if isinstance(address, tuple) and address and address[0] in _WILDCARDS:
        host = "::1" if self.family == socket.AF_INET6 else "127.0.0.1"
        address = (host, *address[1:])
    return _original_bind(self, address)


if getattr(socket.socket.bind, "__name__", "") != "_loopback_bind":
    socket.socket.bind = _loopback_bind
    os.environ["CASES_LOOPBACK_ONLY"] = "1"


def _chain_next_sitecustomize():
    """Run the sitecustomize this one shadows (Debian's /etc/python3.11 one), if any."""
    import importlib.machinery
    import importlib.util

    here = os.path.dirname(os.path.abspath(__file__))
    path = [p for p in sys.path if os.path.abspath(p or ".") != here]
    spec = importlib.machinery.PathFinder.find_spec("sitecustomize", path)
    if spec is None or spec.loader is None or os.path.abspath(spec.origin or "") == os.path.abspath(__file__):
        return
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception:
        pass


_chain_next_sitecustomize()
