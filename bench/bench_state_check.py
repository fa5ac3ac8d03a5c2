"""What the safety checks of a REV restore cost (not a timed test), against the restore itself.

For 400 discs (and any N given): the bare ``stringToScene`` of the old restore; the byte scan of the
class keys; the engine-list rebuild; the live-scene check on a sample and, for comparison, a walk of
every body and contact in Python; the whole ``Rev.restore``; ``RevState.from_bytes`` with the HMAC
(and with ``trust=True``, sha256 only). Medians of interleaved repeats. Then the restore skipped
(yade_rev.live, issue 16): the next increment run from the live scene of a state just saved (only the
engine list replaced, as a restore does) against the same increment from that state restored; they must be
bitwise equal (every run starts from the same bits whatever ran before).

    PYTHONPATH=. OMP_NUM_THREADS=1 /usr/bin/python3 bench/bench_state_check.py [N ...]
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time

import numpy as np

from yade_rev import Rev, RevSpec, RevState, live, omega, restore_gate, scene


def full_walk() -> set[str]:
    """Every class of every body and contact, in Python (what LIVE_SAMPLE avoids)."""
    O = omega()
    found = set()
    for b in O.bodies:
        found.update(type(x).__name__ for x in (b.shape, b.state, b.material, b.bound))
    for i in O.interactions:
        found.update(type(x).__name__ for x in (i.geom, i.phys))
    return found


def bench(n: int, repeat: int = 30) -> None:
    live.set_capacity(0)  # every Rev.restore below restores (the same state would otherwise stay live)
    rev = Rev(RevSpec(n_discs=n))
    _, state = rev.advance(rev.reference, np.array([[0.0, 1e-4], [0.0, -1e-4]]))
    data = state.to_bytes()
    O = omega()
    cases = {
        "stringToScene (old restore)": lambda: O.stringToScene(state.payload),
        "class_inventory (bytes)": lambda: restore_gate.class_inventory(state.payload),
        "engines = engines_for(spec)": lambda: setattr(O, "engines", scene.engines_for(rev.spec)),
        f"live_classes (sample {restore_gate.LIVE_SAMPLE})": restore_gate.live_classes,
        "full walk, all bodies + contacts": full_walk,
        "Rev.restore (all checks)": lambda: rev.restore(state),
        "RevState.from_bytes (HMAC)": lambda: RevState.from_bytes(data),
        "RevState.from_bytes (trust)": lambda: RevState.from_bytes(data, trust=True),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeat):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    live.set_capacity(live.capacity_from_env())
    base = statistics.median(times["stringToScene (old restore)"])
    print(f"\n== {n} discs, {len(O.interactions)} interactions, state {len(data) / 1e3:.0f} kB, median of {repeat}")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:40s} {med * 1e3:7.3f} ms  {med / base:6.1%} of stringToScene")


def skip_restore(n: int, repeat: int = 20) -> None:
    """The restore skipped (yade_rev.live): the next increment run from the live scene of a state just saved
    against the same increment from that state restored; bitwise equal, and what each restore costs."""
    spec = RevSpec(n_discs=n)
    spec = dataclasses.replace(spec, quasi_static=spec.quasi_static.loading_only())
    rev = Rev(spec)
    increment = np.array([[0.3e-3, 0.0], [0.0, -1e-3]])
    results, restore_times = {}, {}
    for capacity in (0, 16):
        live.set_capacity(capacity)
        times = []
        for _ in range(repeat):
            _, state = rev.advance(rev.reference, increment)
            result, _ = rev.advance(state, increment, keep_state=False)
            times.append(result.restore_time)
        results[capacity], restore_times[capacity] = result.P, statistics.median(times)
    live.set_capacity(live.capacity_from_env())
    difference = np.abs(results[16] - results[0]).max() / np.abs(results[0]).max()
    print(
        f"skipping the restore ({n} discs): bitwise equal {np.array_equal(results[16], results[0])} "
        f"(max |dP|/|P| {difference:.1e}); restore {restore_times[0] * 1e3:.2f} ms, skipped "
        f"{restore_times[16] * 1e3:.2f} ms (a fresh engine list)"
    )


if __name__ == "__main__":
    for arg in sys.argv[1:] or ["400"]:
        bench(int(arg))
        skip_restore(int(arg))
