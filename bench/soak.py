"""Soak: a case run again and again for a while, a random worker killed every few seconds to minutes; every
run must end identical to the clean run, and the faults survived are reported (issue 12).

    PYTHONPATH=. /usr/bin/python3 bench/soak.py [--minutes 30] [--every 120] [--case biaxial-drained-lubricated]
        [--preset quick] [--out runs/soak] [--seed 0]

Each soaked run is ``python3 -m cases run CASE --no-direct`` with 2 workers; the killer picks one of the
driver's ``coupling.worker`` children at random and sends it SIGKILL (the driver replaces it and sends the
evaluation again: coupling/recovery.py). Identical: bitwise, or apart by at most 1e-6 of the array's scale
(YADE's documented round-off alternative, coupling/README.md "Pools").
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: What "identical" allows: YADE's rare round-off alternative (tests/coupling/tolerances.py, ROUNDOFF).
ROUNDOFF = 1e-6


def _workers(driver: int) -> list[int]:
    """The pids of the coupling.worker processes whose parent is ``driver``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text().split()
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat[3]) == driver and b"coupling.worker" in cmdline:
            found.append(int(entry.name))
    return found


def _command(case: str, preset: str | None, out: Path) -> list[str]:
    args = [sys.executable, "-m", "cases", "run", case, "--no-direct", "--workers", "2", "--out", str(out)]
    return args + (["--preset", preset] if preset else [])


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    scale = max(float(np.abs(b).max()), 1e-300)
    return a.shape == b.shape and (np.array_equal(a, b) or float(np.abs(a - b).max()) <= ROUNDOFF * scale)


def soak_run(command: list[str], every: float, rng: random.Random, log) -> int:
    """One run with random worker kills; returns the number of kills (raises if the run failed)."""
    with open(log, "w") as handle:
        driver = subprocess.Popen(command, cwd=ROOT, stdout=handle, stderr=handle)
        kills, next_kill = 0, time.monotonic() + rng.uniform(0.5, 1.5) * every
        while driver.poll() is None:
            time.sleep(0.2)
            if time.monotonic() >= next_kill:
                workers = _workers(driver.pid)
                if workers:
                    os.kill(rng.choice(workers), signal.SIGKILL)
                    kills += 1
                next_kill = time.monotonic() + rng.uniform(0.5, 1.5) * every
    if driver.returncode != 0:
        raise RuntimeError(f"a soaked run failed (exit {driver.returncode}): see {log}")
    return kills


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--every", type=float, default=120.0, help="mean seconds between two kills")
    parser.add_argument("--case", default="biaxial-drained-lubricated")
    parser.add_argument("--preset", default=None)
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "soak")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from coupling.runfile import read_run

    rng = random.Random(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    clean = args.out / "clean"
    if not (clean / "run.h5").is_file():
        started = time.monotonic()
        subprocess.run(_command(args.case, args.preset, clean), cwd=ROOT, check=True, capture_output=True)
        print(f"soak: clean run in {time.monotonic() - started:.0f} s")
    reference = read_run(clean / "run.h5")
    deadline, runs, kills, different = time.monotonic() + 60 * args.minutes, 0, 0, []
    while time.monotonic() < deadline:
        out = args.out / f"soaked-{runs}"
        kills += soak_run(_command(args.case, args.preset, out), args.every, rng, args.out / f"soaked-{runs}.log")
        result = read_run(out / "run.h5")
        if not all(_same(result.field(n), reference.field(n)) for n in ("u", "F", "P")):
            different.append(out)
        runs += 1
        print(f"soak: run {runs} done, {kills} worker kills survived so far, {len(different)} different")
    print(f"soak: {runs} runs in {args.minutes:g} min, {kills} worker kills survived, "
          f"{'all identical to the clean run' if not different else f'DIFFERENT: {different}'}")  # fmt: skip
    return 1 if different else 0


if __name__ == "__main__":
    sys.exit(main())
