"""How often YADE's restored runs are not bitwise reproducible within one process (not a timed test).

Every REV run starts from a restored state, which makes runs reproducible whatever ran before in
the process (YADE-NOTES, "Determinism") -- nearly always. This script repeats the same four runs
(one committed state, four increments, fixed step counts) many times in one process and, between
runs, allocates and frees memory as a long-lived process does (a pytest session, a worker that
receives messages, h5py, logging). It prints how many runs differ from the first run of their
increment, and by how much.

Measured here (64 discs, 2026-12-16): 2 of 1500 runs differed in one process, 1 of 300 in another,
0 of 1500 in a third; every differing run took the same alternative trajectory (positions 1.4e-15
apart, P 1.5e-5 apart, relative 1e-10, same contacts in the same order). Without the churn between
runs, 0 differences in 50 fresh processes x 30 runs. So the trajectory depends, at round-off level and
rarely, on the process's heap layout -- an alignment-dependent path in YADE's C++ (valgrind finds no
uninitialised or invalid read; the wall-clock Scene.speed field, the only other byte that differs
between saved states, does not change the result).

    PYTHONPATH=. /usr/bin/python3 bench/bench_determinism.py [--runs 1500] [--seed 2] [--discs 64]
"""

from __future__ import annotations

import argparse
import random
import tempfile

import numpy as np

from yade_rev import Rev, RevSpec, set_threads

CHURN_SIZES = (16, 24, 48, 64, 100, 200, 512, 1000, 4000, 20000)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1500)
    parser.add_argument("--seed", type=int, default=2, help="seed of the allocation churn")
    parser.add_argument("--discs", type=int, default=64)
    parser.add_argument("--no-churn", action="store_true", help="repeat the runs without allocating in between")
    args = parser.parse_args()
    set_threads(1)
    rev = Rev(RevSpec(n_discs=args.discs, seed=11), cache_dir=tempfile.mkdtemp(prefix="bench-determinism-"))
    step = np.array([[3e-4, 0.0], [0.0, -2e-3]])
    _, state = rev.advance(rev.reference, np.array([[6e-4, 0.0], [0.0, -2e-3]]))
    _, state = rev.advance(state, step)
    increments = [step + 1e-4 * np.eye(4)[k].reshape(2, 2) for k in range(4)]
    n_steps = 2100

    def run(k: int) -> np.ndarray:
        result, _ = rev.advance(state, increments[k], keep_state=False, n_steps=n_steps)
        return result.P

    first = [run(k) for k in range(4)]
    churn = random.Random(args.seed)
    alive: list[bytearray] = []
    differing: list[tuple[int, float]] = []
    for i in range(args.runs):
        if not args.no_churn:
            alive += [bytearray(churn.choice(CHURN_SIZES)) for _ in range(churn.randint(0, 400))]
            churn.shuffle(alive)
            del alive[: len(alive) // 2]
        k = i % 4
        P = run(k)
        if not np.array_equal(P, first[k]):
            differing.append((i, float(np.abs(P - first[k]).max() / np.abs(first[k]).max())))
    print(f"{args.discs} discs, {args.runs} runs from one restored state ({'no churn' if args.no_churn else 'churn'})")
    print(f"runs differing from the first of their increment: {len(differing)} ({len(differing) / args.runs:.2%})")
    for i, rel in differing[:10]:
        print(f"  run {i}: max |P - P_first| / max |P_first| = {rel:.2e}")


if __name__ == "__main__":
    main()
