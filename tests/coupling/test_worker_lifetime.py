"""A worker process does not outlive its coordinator (killed by yade-batch, a scheduler, a user).

An idle worker would see its pipe close anyway; a busy one (here: preparing a 400-disc sample, many
seconds) would keep computing until its next read, unless the kernel signals it (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COORDINATOR = """
import sys, threading, time
from coupling.pools import ProcessPool
from coupling.protocol import Setup
from yade_rev import RevSpec
pool = ProcessPool(1)
print(pool.worker_pids[0], flush=True)
setup = Setup(gauss_points=(0,), spec=RevSpec(n_discs=400, seed=12345).to_dict(), cache_dir=sys.argv[1])
threading.Thread(target=pool.setup, args=([setup],), daemon=True).start()
time.sleep(600)
"""


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for init to reap it counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[-1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def test_a_busy_worker_dies_with_a_killed_coordinator(tmp_path):
    coordinator = subprocess.Popen(
        [sys.executable, "-c", COORDINATOR, str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    worker = int(coordinator.stdout.readline())
    time.sleep(1.5)  # the worker is now preparing the sample (it takes far longer than this)
    assert _alive(worker)
    coordinator.send_signal(signal.SIGKILL)  # no chance to close its pool
    coordinator.wait()
    deadline = time.monotonic() + 3.0
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    alive = _alive(worker)
    if alive:
        os.kill(worker, signal.SIGKILL)
    assert not alive, "the worker outlived its coordinator by 3 s"
    assert not list(tmp_path.glob("*.state")), "the preparation finished before the worker was stopped"
