"""Worker faults: a worker killed mid-iteration is replaced and the run's results are those of
an uninterrupted run; a REV's own failure reaches fem as a failed evaluation (a step cut), not an abort.
Real worker processes and YADE, a 64-disc REV, one Q8 element (4 Gauss points, 2 workers), 2 steps; the
faults are injected through coupling.pools.FAULT_ENV."""

from __future__ import annotations

import pytest

from coupling import DemMaterial
from coupling.errors import WorkerError
from coupling.pools import FAULT_ENV
from fem.solver import Stepping, solve
from tests.coupling.reproduce import assert_reproduced
from tests.coupling.test_run import NEWTON, drained_problem


def _run(spec, cache, monkeypatch, fault: str | None):
    if fault is None:
        monkeypatch.delenv(FAULT_ENV, raising=False)
    else:
        monkeypatch.setenv(FAULT_ENV, fault)
    with DemMaterial(spec, 4, pool="process", workers=2, cache_dir=cache) as material:
        result = solve(drained_problem(material, spec.sigma0), Stepping(n_steps=2, min_increment=0.1), NEWTON)
        return result, material.recovery.replacements, material.stats.total.runs


@pytest.fixture(scope="module")
def clean(small_spec, rev_cache):
    with pytest.MonkeyPatch.context() as monkeypatch:
        return _run(small_spec, rev_cache, monkeypatch, None)


@pytest.mark.parametrize("fault", ["1:kill@2", "0:kill@4"])
def test_a_killed_worker_is_replaced_and_the_results_are_the_uninterrupted_ones(
    small_spec, rev_cache, monkeypatch, clean, fault
):
    result, replacements, _ = _run(small_spec, rev_cache, monkeypatch, fault)
    reference = clean[0]
    assert replacements == 1 and clean[1] == 0
    assert [r.cuts for r in result.history] == [r.cuts for r in reference.history]
    assert_reproduced("u after a worker was killed", result.state.displacement, reference.state.displacement)
    assert_reproduced("P after a worker was killed", result.fields[-1].P, reference.fields[-1].P)


def test_a_rev_failure_cuts_the_step_instead_of_aborting(small_spec, rev_cache, monkeypatch, clean):
    result, replacements, _ = _run(small_spec, rev_cache, monkeypatch, "1:raise@2")
    assert replacements == 0 and result.state.load_factor == 1.0
    assert sum(r.cuts for r in result.history) == 1 > sum(r.cuts for r in clean[0].history)


def test_without_a_replaceable_pool_a_dead_worker_stops_the_run(small_spec, rev_cache, monkeypatch):
    """Companion: the same kill with recovery switched off ends the run with the worker named."""
    monkeypatch.setenv(FAULT_ENV, "1:kill@2")
    with DemMaterial(small_spec, 4, pool="process", workers=2, cache_dir=rev_cache) as material:
        material.recovery.enabled = False
        with pytest.raises(WorkerError, match="worker 1: died"):
            solve(drained_problem(material, small_spec.sigma0), Stepping(n_steps=2, min_increment=0.1), NEWTON)


def test_the_fault_variable_is_read_per_worker():
    from coupling.exchange import worker_fault

    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv(FAULT_ENV, "0:raise@3, 1:kill@2,bogus")
        assert worker_fault(0) == ("raise", 3) and worker_fault(1) == ("kill", 2) and worker_fault(2) is None
