"""Boundary-condition wiring ONLY: the paper cases' fem problems solved with a prestressed
Neo-Hookean verification material (no DEM, no coupling). These check that the case files produce
the intended kinematics (oedometric, drained with lateral pressure sigma0, isochoric), not any
granular result."""

from __future__ import annotations

import numpy as np
import pytest

from cases import build
from cases.config import load_case
from fem import materials, solver
from fem.assembly import Assembler

SIGMA0 = 1.0e5


def _solve(name, n_steps=3, **over):
    case = load_case(
        name,
        overrides=[
            f"loading.n_steps={n_steps}",
            "loading.axial_strain=0.02",
            *[f"{k}={v}" for k, v in over.items()],
        ],
    )
    mesh = build.make_mesh(case)
    material = materials.Prestressed(materials.NeoHookean(mu=30 * SIGMA0, lam=50 * SIGMA0), -SIGMA0 * np.eye(2))
    problem = build.problem(case, material, mesh)
    result = solver.solve(problem, case.stepping, solver.NewtonSettings(residual_tolerance=1e-10, criterion="residual"))
    return case, mesh, result


def test_neohookean_wiring_oedometer_is_oedometric():
    _case, _mesh, result = _solve("oedometer")
    F = result.fields[-1].F
    np.testing.assert_allclose(F, np.broadcast_to(np.diag([1.0, 0.98]), F.shape), atol=1e-10)


def test_neohookean_wiring_drained_holds_the_lateral_pressure():
    _case, _mesh, result = _solve("biaxial-drained-lubricated")
    assert result.initial_imbalance is not None and result.initial_imbalance < 1e-8
    s = result.fields[-1].cauchy
    np.testing.assert_allclose(s[:, 0, 0], -SIGMA0, rtol=1e-8)  # lateral Cauchy stress = pressure
    assert np.ptp(result.fields[-1].F, axis=0).max() < 1e-9  # homogeneous
    assert result.fields[-1].F[0, 0, 0] > 1.0  # the lubricated sample bulges out


def test_neohookean_wiring_rough_platen_is_not_homogeneous():
    _case, mesh, result = _solve("biaxial-drained-rough")
    top = mesh.node_set("top")
    np.testing.assert_allclose(result.fields[-1].displacement[top, 0], 0.0, atol=1e-14)
    assert np.ptp(result.fields[-1].F[:, 0, 0]) > 1e-4


@pytest.mark.parametrize("steps", [3])
def test_neohookean_wiring_undrained_keeps_the_area(steps):
    _case, mesh, result = _solve("biaxial-undrained", n_steps=steps)
    asm = Assembler(mesh)
    for f in result.fields:
        assert abs(asm.current_area(f.displacement) / asm.reference_area - 1.0) < 1e-12
    u = result.fields[-1].displacement
    stretch = u[mesh.node_set("right"), 0] - u[mesh.node_set("left"), 0]
    np.testing.assert_allclose(stretch, 1.0 / 0.98 - 1.0, rtol=1e-12)  # the periodic sides move apart
    np.testing.assert_allclose(u[mesh.node_set("bottom-left"), 0], 0.0, atol=1e-15)  # pinned
    assert np.ptp(result.fields[-1].F, axis=0).max() < 1e-9  # homogeneous (isotropic: no shear)
