"""A REV cache entry whose checksum and signature are valid but whose payload YADE cannot restore is
rebuilt once, not used by every run."""

from __future__ import annotations

from yade_rev import Rev, RevSpec
from yade_rev.state import RevState


def test_a_poisoned_cache_entry_is_prepared_again(tmp_path):
    spec = RevSpec(n_discs=50, seed=3)
    good = Rev(spec, cache_dir=tmp_path).reference
    poisoned = RevState(F=good.F, P=good.P, cauchy=good.cauchy, spec_key=good.spec_key, payload=good.payload[:4000])
    poisoned.save(Rev(spec, cache_dir=tmp_path).cache_path)  # signed with this user's key: only YADE can tell
    rebuilt = Rev(spec, cache_dir=tmp_path).reference
    assert rebuilt.payload != poisoned.payload and len(rebuilt.payload) == len(good.payload)
    assert RevState.load(Rev(spec, cache_dir=tmp_path).cache_path).payload == rebuilt.payload
