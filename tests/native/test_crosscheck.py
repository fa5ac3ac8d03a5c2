"""YADE and the native DEM from the same consolidated YADE sample: the same REV to within 2 %."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from yade_rev import RevSpec, export, make_rev, scene
from yade_rev.errors import SpecError
from yade_rev.native.rev import NativeRev

# Elastic paths from the consolidated state: isotropic compression and pure shear (two amplitudes).
INCREMENTS = {
    "isotropic-1e-5": np.diag([-1e-5, -1e-5]),
    "isotropic-1e-4": np.diag([-1e-4, -1e-4]),
    "pure-shear-1e-5": np.diag([1e-5, -1e-5]),
    "pure-shear-1e-4": np.diag([1e-4, -1e-4]),
    "simple-shear-1e-4": np.array([[0.0, 1e-4], [0.0, 0.0]]),
}


def test_the_engine_field_keeps_yade_keys_and_validates():
    spec = RevSpec(n_discs=100)
    assert "engine" not in spec.to_dict()
    native = dataclasses.replace(spec, engine="native")
    assert native.key() != spec.key() and RevSpec.from_dict(native.to_dict()) == native
    with pytest.raises(SpecError, match="engine"):
        RevSpec(engine="lammps")
    with pytest.raises(SpecError, match="native"):
        RevSpec(engine="native", numerical_damping=0.1)


def test_the_imported_sample_is_yades(yade100, native100):
    assert isinstance(native100, NativeRev)
    yade100.restore(yade100.reference)
    sample = export.sample_from_scene()
    assert len(sample.i) > 150 and np.count_nonzero(sample.ft) > 100
    # Forces recomputed from the imported geometry and history: YADE's stress to 1e-5 (YADE's stored
    # forces are one step older than the positions).
    sigma = yade100.reference.cauchy
    np.testing.assert_allclose(native100.reference.cauchy, sigma, atol=1e-5 * np.abs(sigma).max())
    assert native100.coordination_number() == pytest.approx(yade100.report.coordination, abs=0.02)


def test_a_native_state_exported_into_yade_gives_yades_stress(yade100, native100):
    result, state = native100.advance(native100.reference, INCREMENTS["pure-shear-1e-4"])
    native100.restore(state)
    export.scene_from_sample(yade100.spec, native100.sample())
    yade_sigma = scene.cauchy_stress()
    np.testing.assert_allclose(yade_sigma, result.cauchy, atol=1e-4 * np.abs(result.cauchy).max())
    yade100.restore(yade100.reference)  # leave the live scene as the other tests expect it


@pytest.mark.parametrize("name", sorted(INCREMENTS))
def test_both_engines_give_the_same_stress_on_elastic_increments(yade100, native100, name):
    dF = INCREMENTS[name]
    sigma0 = yade100.reference.cauchy
    r_yade, _ = yade100.advance(yade100.reference, dF, keep_state=False)
    r_native, _ = native100.advance(native100.reference, dF, keep_state=False)
    scale = np.abs(r_yade.cauchy).max()
    increment = np.abs(r_yade.cauchy - sigma0).max()
    difference = np.abs(r_native.cauchy - r_yade.cauchy).max()
    assert difference < 0.02 * scale  # the acceptance: the stress tensor within 2 %
    # And the stress increment itself within 2 % (measured: 0.01-0.3 %).
    assert difference < 0.02 * increment, f"{name}: {difference / increment:.2%} of the increment"
    assert r_native.dem_steps == r_yade.dem_steps


def test_a_native_spec_runs_without_yade_once_cached(native100, cache_dir):
    """A second handle loads the native reference from the cache: no reference_source needed."""
    again = NativeRev(native100.spec, cache_dir)
    assert again.reference.to_bytes() == native100.reference.to_bytes()
    r1, s1 = again.advance(again.reference, INCREMENTS["isotropic-1e-5"])
    r2, s2 = make_rev(native100.spec, cache_dir).advance(native100.reference, INCREMENTS["isotropic-1e-5"])
    assert s1.to_bytes() == s2.to_bytes()  # deterministic: bitwise the same state
    np.testing.assert_array_equal(r1.P, r2.P)


def test_a_rev_of_a_native_spec_is_yade(spec100, cache_dir):
    """yade_rev.Rev always runs YADE (the direct DEM of a native case): its cache never meets the native one."""
    from yade_rev import Rev

    native_spec = dataclasses.replace(spec100, engine="native")
    rev = Rev(native_spec, cache_dir)
    assert rev.spec.engine == "yade" and rev.cache_path != make_rev(native_spec, cache_dir).cache_path
