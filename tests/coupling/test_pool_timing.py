"""A pool's timing hook: every call reported with its wall time in the FEM process and, for evaluate, each
worker's own wall time, REV runs and DEM steps, as their replies' CallStats say (real REVs, 64 discs)."""

from __future__ import annotations

import numpy as np
import pytest

from coupling.exchange import PoolCall
from coupling.pools import make_pool
from coupling.protocol import Evaluate, EvaluateReply, Setup


@pytest.mark.parametrize("kind", ["inprocess", "process"])
def test_every_call_is_timed_with_the_workers_own_cost(kind, rev_cache, small_spec, compression):
    setups = [Setup(gauss_points=(gp,), spec=small_spec.to_dict(), cache_dir=str(rev_cache)) for gp in (0, 1)]
    none = np.zeros((0, 2, 2))
    # Worker 0 runs its REV, worker 1 is asked nothing.
    messages = [Evaluate(gauss_points=(0,), increments=compression[None], offsets=none), None]
    calls: list[PoolCall] = []
    pool = make_pool(kind, 2)
    try:
        pool.setup(setups)  # before the hook: not reported
        pool.timing = calls.append
        replies = pool.evaluate(messages)
        pool.revert()
        pool.timing = None
        pool.commit()  # after it: not reported either
    finally:
        pool.close()
    assert [call.name for call in calls] == ["evaluate", "revert"]
    evaluate, revert = calls
    stats = replies[0].stats
    assert isinstance(replies[0], EvaluateReply) and replies[1] is None
    assert evaluate.worker_wall == (stats.wall_time, 0.0) and stats.wall_time > 0
    assert evaluate.runs == (stats.runs, 0) and stats.runs == 1
    assert evaluate.dem_steps == (stats.dem_steps, 0) and stats.dem_steps > 0
    # The FEM process waited at least as long as the worker worked.
    assert evaluate.wall_time >= stats.wall_time
    assert revert.wall_time > 0 and revert.worker_wall == revert.runs == revert.dem_steps == ()
