"""Running one side of the benchmark in a child process: wall time and the peak memory of its process tree.

Memory is the sum of the proportional set sizes (PSS, /proc/PID/smaps_rollup) of the child and all its
descendants (the FEM process and its worker processes), sampled every ``interval`` seconds: pages the
forked workers share with their parent count once, split between them.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class ChildRun:
    """The outcome of :func:`run_child`: exit status, wall time (s), peak PSS of the tree (MB), CPU time.

    ``cpu_time``: user + system seconds of the child and every descendant it waited for (its workers),
    less sensitive than wall time to other jobs on a shared machine. ``timed_out``: killed at the timeout.
    """

    returncode: int
    wall_time: float
    peak_pss_mb: float
    peak_processes: int
    log: Path
    cpu_time: float = 0.0
    timed_out: bool = False


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                text = handle.read()
        except OSError:
            continue
        ppid = int(text.rsplit(")", 1)[1].split()[1])
        tree.setdefault(ppid, []).append(int(entry))
    return tree


def _pss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/smaps_rollup") as handle:
            for line in handle:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def tree_pss_kb(root: int) -> tuple[int, int]:
    """(PSS in kB summed over ``root`` and its descendants, number of processes)."""
    tree = _children()
    todo, total, count = [root], 0, 0
    while todo:
        pid = todo.pop()
        total += _pss_kb(pid)
        count += 1
        todo.extend(tree.get(pid, []))
    return total, count


def run_child(
    argv: list[str],
    *,
    log: Path,
    env: dict | None = None,
    cwd: Path | None = None,
    timeout: float | None = None,
    interval: float = 0.5,
) -> ChildRun:
    """Run ``argv`` (stdout and stderr to ``log``), sampling its tree's memory until it ends."""
    log = Path(log)
    log.parent.mkdir(parents=True, exist_ok=True)
    peak = [0, 0]
    timed_out = False
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "w") as out:
        t0 = time.perf_counter()
        # Its own session: on a timeout the whole group (the child and its workers) is killed, nothing else.
        child = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd, start_new_session=True)
        done = threading.Event()

        def sample() -> None:
            while not done.is_set():
                kb, n = tree_pss_kb(child.pid)
                peak[0], peak[1] = max(peak[0], kb), max(peak[1], n)
                done.wait(interval)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        try:
            returncode = child.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            os.killpg(child.pid, signal.SIGKILL)
            returncode = child.wait()
        finally:
            done.set()
            sampler.join()
        wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return ChildRun(returncode, wall, peak[0] / 1024.0, peak[1], log, cpu, timed_out)
