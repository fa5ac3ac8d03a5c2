"""A worker process's log records reach the FEM side's log (and so the run log), named by worker."""

from __future__ import annotations

import logging

import numpy as np

from coupling.exchange import LogCollector, delivered
from coupling.pools import ProcessPool
from coupling.protocol import MAX_LOG_RECORDS, Ack, Evaluate, EvaluateReply, Setup


def test_records_of_a_worker_process_are_logged_with_its_replies(rev_cache, small_spec, caplog):
    setups = [Setup(gauss_points=(gp,), spec=small_spec.to_dict(), cache_dir=str(rev_cache)) for gp in (0, 1)]
    zero, none = np.zeros((1, 2, 2)), np.zeros((0, 2, 2))
    at_rest = [Evaluate(gauss_points=(gp,), increments=zero, offsets=none) for gp in (0, 1)]
    pool = ProcessPool(2)
    try:
        with caplog.at_level(logging.INFO):
            pool.setup(setups)
            replies = pool.evaluate(at_rest)
    finally:
        pool.close()
    assert all(isinstance(reply, EvaluateReply) for reply in replies), "a reply still in its envelope"
    # yade_rev logs at INFO, in the worker process, that it loaded the prepared sample from the cache.
    loaded = [r for r in caplog.records if r.name == "yade_rev.rev" and "loaded the prepared REV" in r.getMessage()]
    assert sorted(r.getMessage().split(":")[0] for r in loaded) == ["worker 0", "worker 1"], caplog.text
    assert all(r.levelno == logging.INFO for r in loaded)


def test_a_flood_of_records_is_bounded_and_counted(caplog):
    collector = LogCollector()
    source = logging.getLogger("tests.flood")
    source.addHandler(collector)
    source.propagate = False
    try:
        source.setLevel(logging.DEBUG)
        source.debug("below INFO: not forwarded")
        for index in range(MAX_LOG_RECORDS + 7):
            source.warning("relaxation %d did not converge", index)
    finally:
        source.removeHandler(collector)
        source.propagate = True
    envelope = collector.take(Ack(3))
    assert collector.take(Ack(3)) == Ack(3), "records sent twice"
    with caplog.at_level(logging.INFO):
        assert delivered(3, envelope) == Ack(3)
    messages = [r.getMessage() for r in caplog.records]
    assert messages[0] == "worker 3: relaxation 0 did not converge"
    assert len(messages) == MAX_LOG_RECORDS + 1
    assert messages[-1] == "worker 3: 7 more log records of one call not forwarded"
