"""The REV workers' allocator (yade_rev.allocator): jemalloc by default, the system's on request, the
same results either way."""

from __future__ import annotations

import numpy as np
import pytest

from coupling import DemMaterial
from tests.coupling.reproduce import assert_reproduced
from yade_rev import allocator
from yade_rev.errors import SpecError

needs_jemalloc = pytest.mark.skipif(
    allocator.jemalloc_library() is None, reason="libjemalloc2 is not installed (make deps installs it)"
)


def _worker_allocator_and_outputs(spec, cache, F):
    with DemMaterial(spec, 2, pool="process", workers=1, cache_dir=cache) as material:
        used = allocator.in_use(material.pool.worker_pids[0])
        P, A = material.evaluate(F)
        material.commit()
        P2, _ = material.evaluate(F + (F - np.eye(2)))
    return used, (P, A, P2)


@needs_jemalloc
def test_workers_run_on_jemalloc_by_default_and_on_the_system_allocator_on_request(
    small_spec, rev_cache, compression, monkeypatch
):
    F = np.stack([np.eye(2) + compression, np.eye(2) + 0.5 * compression])
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    monkeypatch.delenv(allocator.ENV_ALLOCATOR, raising=False)
    used_default, outputs_default = _worker_allocator_and_outputs(small_spec, rev_cache, F)
    monkeypatch.setenv(allocator.ENV_ALLOCATOR, "system")
    used_system, outputs_system = _worker_allocator_and_outputs(small_spec, rev_cache, F)
    assert (used_default, used_system) == ("jemalloc", "system")
    # The allocator moves YADE's objects, not its arithmetic (bitwise but for YADE's rare round-off
    # alternative: tests/coupling/reproduce.py).
    for name, a, b in zip(("P", "A", "P after a commit"), outputs_default, outputs_system, strict=True):
        assert_reproduced(f"{name}, jemalloc vs system allocator", a, b)


def test_an_unknown_allocator_is_refused_by_name():
    with pytest.raises(SpecError, match=r"'tcmalloc'.*jemalloc, system"):
        allocator.environment({allocator.ENV_ALLOCATOR: "tcmalloc"})


@needs_jemalloc
def test_a_preload_of_the_users_is_kept_and_the_system_choice_adds_none():
    assert allocator.environment({"LD_PRELOAD": "libother.so"})["LD_PRELOAD"] == "libother.so"
    assert "LD_PRELOAD" not in allocator.environment({allocator.ENV_ALLOCATOR: "system"})
    assert allocator.environment({})["LD_PRELOAD"] == allocator.jemalloc_library()
