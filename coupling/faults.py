"""Fault injection for the tests: ``COUPLING_FAULT="W:kill@N,W2:raise@M,driver:kill@K"``.

"W:kill@N" makes worker W kill itself (SIGKILL) on its N-th Evaluate, "W:raise@N" makes that Evaluate fail
as a REV failure would (coupling.pools.serve); "driver:kill@K" kills the driver right after step K is saved
(coupling.recorder). Replacement workers never inherit it (coupling.pools.ProcessPool.replace).
"""

from __future__ import annotations

import os

FAULT_ENV = "COUPLING_FAULT"


def injected_fault(target: str) -> tuple[str, int] | None:
    """The (action, count) FAULT_ENV gives ``target`` (a worker index as text, or "driver"), or None."""
    for item in os.environ.get(FAULT_ENV, "").split(","):
        name, _, rest = item.strip().partition(":")
        action, _, count = rest.partition("@")
        if name == target and action in ("kill", "raise") and count.isdigit():
            return action, int(count)
    return None
