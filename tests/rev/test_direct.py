"""Direct-DEM paths on one REV: F exact at the records; the drained servo holds sigma_xx, sigma_xy."""

from __future__ import annotations

import numpy as np
import pytest

from yade_rev import QuasiStatic, SpecError
from yade_rev.direct import run_path

QS = QuasiStatic(steps_per_strain=5e5)


@pytest.mark.parametrize("shear", ["stress", "strain"])
@pytest.mark.parametrize("kind", ["oedometer", "undrained"])
def test_strain_paths_hit_their_F(rev100, kind, shear):
    r = run_path(rev100, kind, 4e-3, 4, quasi_static=QS, shear=shear)
    eps = np.linspace(0, 4e-3, 5)
    np.testing.assert_allclose(r.axial_strain, eps, atol=1e-14)
    lateral = np.ones(5) if kind == "oedometer" else 1 / (1 - eps)
    np.testing.assert_allclose(r.F[:, 0, 0], lateral, atol=1e-13)
    np.testing.assert_allclose(r.F[:, 1, 0], 0, atol=0)
    if shear == "strain":
        np.testing.assert_allclose(r.F[:, 0, 1], 0, atol=1e-15)
    else:
        # the servo shears the cell as much as it takes to keep the shear stress at zero
        assert np.max(np.abs(r.cauchy[:, 0, 1])) < 0.02 * rev100.spec.sigma0
        assert np.max(np.abs(r.F[:, 0, 1])) > 0
    assert r.cauchy.shape == (5, 2, 2) and list(r.dem_steps) == [0, 500, 1000, 1500, 2000]
    assert np.all(np.diff(r.cauchy[:, 1, 1]) < 0)  # axial compression grows
    if kind == "undrained":
        np.testing.assert_allclose(r.volumetric_strain, 0, atol=1e-13)
    else:
        k0 = r.cauchy[-1, 0, 0] / r.cauchy[-1, 1, 1]
        assert 0.2 < k0 < 0.8


def test_drained_servo_holds_the_lateral_stress(rev100):
    s0 = rev100.spec.sigma0
    r = run_path(rev100, "drained", 4e-3, 4, lateral_stress=s0, quasi_static=QS)
    np.testing.assert_allclose(r.axial_strain, np.linspace(0, 4e-3, 5), atol=1e-14)
    assert np.max(np.abs(r.cauchy[:, 0, 0] + s0)) < 0.02 * s0
    assert np.max(np.abs(r.cauchy[:, 0, 1])) < 0.02 * s0
    assert r.q[-1] > 0.5 * s0  # deviatoric stress built up
    assert r.volumetric_strain[1] < 0  # contraction first


def test_bad_path_arguments(rev100):
    with pytest.raises(SpecError, match="kind = 'triaxial'"):
        run_path(rev100, "triaxial", 1e-3, 1)
    with pytest.raises(SpecError, match="axial_strain"):
        run_path(rev100, "oedometer", -1e-3, 1)
    with pytest.raises(SpecError, match="shear = 'free'"):
        run_path(rev100, "oedometer", 1e-3, 1, shear="free")
    with pytest.raises(SpecError, match=r"lateral_stress = 5\.0: expected None"):
        run_path(rev100, "oedometer", 1e-3, 1, lateral_stress=5.0)


def test_a_relaxed_path_relaxes_before_every_record(rev100):
    """relax=True: the same F at the records, each read after the REV's relaxation (the twin of a
    homogeneous FEM x DEM run at the same settings), which costs at least min_relax_steps per record."""
    from yade_rev import scene

    qs = QuasiStatic(steps_per_strain=5e5, min_relax_steps=100, relax_tolerance=1e-3)
    loaded = run_path(rev100, "undrained", 4e-3, 4, quasi_static=qs, shear="strain")
    relaxed = run_path(rev100, "undrained", 4e-3, 4, quasi_static=qs, shear="strain", relax=True)
    assert scene.unbalanced() <= 1e-3  # the live scene is the last record's, relaxed
    np.testing.assert_allclose(relaxed.F, loaded.F, atol=1e-13)
    assert np.all(np.diff(relaxed.dem_steps) >= np.diff(loaded.dem_steps) + 1 + 100)
    # Relaxing at fixed F unloads the sample a little: less axial stress at every record.
    assert np.all(relaxed.cauchy[1:, 1, 1] > loaded.cauchy[1:, 1, 1])
