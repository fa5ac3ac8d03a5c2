"""Which Gauss points hold the same REV state: the driver's mirror of the workers' state keys.

A worker names a state by its history (coupling.keys.state_key of the sample and of every increment
committed since), so two points whose keys are equal hold bitwise-identical states, and two points with
equal keys and equal increments must get bitwise-equal answers. Within one worker the store's dedupe
guarantees it (one run); across workers it holds only as long as YADE repeats a run bitwise, which it
does not always: about one run in 1000 takes a round-off alternative 1e-10 apart (bench/bench_determinism.py).
Measured at paper size (lubricated, 16 points on 2 workers): one such event at step 12 split the
homogeneous field (F spread 1e-10, then 3e-4 two steps later, past the peak), and every later step ran
16 distinct REVs (542 runs instead of 24-51). The material therefore answers each group of identical
(key, increment) points with its first point's results, whichever worker computed the others.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from coupling.keys import state_key

#: Increments of one state closer than this (largest entry) are one increment (StateIdentity.snap): about
#: 1e-9, five orders below the smallest increments Newton asks for and far below the REV's noise, but
#: above the FEM's round-off in the F of points that should be equal, which an ill-conditioned tangent
#: amplifies: measured 5e-12 (several 2^-40 grid steps) at step 7 of the paper-size oedometer.
SNAP_TOLERANCE = 2.0**-30


class StateIdentity:
    """The state key of every Gauss point, kept as the workers keep theirs (dedupe on).

    spec: the RevSpec; seeds: one seed per point or None (all the spec's sample); keys: the committed
    keys of a checkpoint (gauss point -> key) when resuming.
    """

    def __init__(self, spec, n_gauss_points: int, seeds=None, keys: dict[int, str] | None = None):
        if keys is not None:
            self.keys = [keys[g] for g in range(n_gauss_points)]
            return
        seeds = [spec.seed] * n_gauss_points if seeds is None else list(seeds)
        samples = {seed: spec if seed == spec.seed else dataclasses.replace(spec, seed=seed) for seed in set(seeds)}
        self.keys = [state_key("reference", samples[seed].key()) for seed in seeds]

    def snap(self, increments: np.ndarray, tolerance: float = 0.0, run=None) -> tuple[np.ndarray, np.ndarray]:
        """Group the points: a point whose key equals an earlier point's and whose increment is within
        ``tolerance`` of that point's (largest entry of the difference) is its twin. Returns the increments
        (n_gp, 2, 2) with every twin given its representative's, and the representative (n_gp,) of each
        point (a point without an earlier twin is its own). ``run`` (n_gp,) bool: only these points' REVs run
        (coupling.selective), the others are nobody's twin.

        Why a tolerance: the FEM computes the F of points that should be equal through different shape
        functions, so they differ by round-off (1e-15 to 1e-14, up to 5e-12 through an ill-conditioned
        tangent), and rounding to the material's 2^-40 grid puts them one or more grid steps apart.
        Measured at paper size (oedometer, 16 points): from step 7 on, every step ran 64-112 REV runs
        instead of 14 for that reason alone (SNAP_TOLERANCE).
        """
        increments = np.array(increments, dtype=float)
        same = np.arange(len(increments))
        groups: dict[str, list[int]] = {}
        for g, key in enumerate(self.keys):
            if run is not None and not run[g]:
                continue
            for rep in groups.setdefault(key, []):
                if np.abs(increments[g] - increments[rep]).max() <= tolerance:
                    same[g] = rep
                    increments[g] = increments[rep]
                    break
            else:
                groups[key].append(g)
        return increments, same

    def commit(self, increments: np.ndarray) -> None:
        """The increments (n_gp, 2, 2) of the committed trials extend every point's history (a zero
        increment leaves the state as it was: the store commits the state itself, coupling.store)."""
        self.keys = [
            state_key(key, _canonical(inc), b"") if np.any(inc) else key
            for key, inc in zip(self.keys, increments, strict=True)
        ]


def _canonical(increment: np.ndarray) -> bytes:
    """The bytes a worker hashes for an increment (contiguous float64, -0.0 as 0.0)."""
    return (np.ascontiguousarray(increment, dtype=float) + 0.0).tobytes()
