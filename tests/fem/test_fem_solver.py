"""Newton solver: patch test, quadratic convergence, closed forms, constraints, prestress, cuts, restart."""

from __future__ import annotations

import dataclasses
import logging
from itertools import pairwise

import numpy as np
import pytest
from helpers import distorted_rectangle, isochoric_rectangle, rough_compression
from scipy.optimize import fsolve

from fem.assembly import Assembler
from fem.boundary import Dirichlet, IsochoricSide, Periodic, Pressure, Tie
from fem.errors import ConvergenceError, EquilibriumError, SettingsError
from fem.materials import NeoHookean, Prestressed, SaintVenantKirchhoff
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, SolverState, Stepping, solve

MU, LAM = 1.0, 2.0
TIGHT = NewtonSettings(residual_tolerance=1e-13, criterion="residual", max_iterations=25)


def asymptotic_ratios(residuals) -> list[float]:
    """log(r_k+1) / log(r_k) for r_k < 1e-3 (asymptotic) and r_k+1 > 1e-12 (above the ~1e-15 round-off)."""
    r = np.asarray(residuals)
    return [np.log(b) / np.log(a) for a, b in pairwise(r) if a < 1e-3 and b > 1e-12]


@pytest.mark.parametrize("element", ["Q4", "Q8", "Q9", "T3", "T6"])
@pytest.mark.parametrize("material", [NeoHookean(MU, LAM), SaintVenantKirchhoff(E=1.0, nu=0.3)])
def test_patch_test_on_distorted_mesh(element, material):
    mesh = distorted_rectangle(element)
    F0 = np.array([[1.2, 0.1], [-0.05, 0.9]])
    boundary = mesh.node_sets["boundary"]
    target = mesh.nodes @ (F0 - np.eye(2)).T  # u = (F0 - I) X
    conditions = [Dirichlet("boundary", c, target[boundary, c]) for c in range(2)]
    result = solve(Problem(mesh, material, conditions), Stepping(n_steps=2), TIGHT)
    F = result.fields[-1].F
    assert np.abs(F - F0).max() < 1e-12
    assert np.abs(result.state.displacement - target).max() < 1e-12


def _rough_compression(nx=4, strain=0.3):
    return rough_compression(NeoHookean(MU, LAM), strain, nx)


@pytest.mark.parametrize("predictor", ["dirichlet", "tangent"])
def test_quadratic_convergence_on_rough_compression(predictor):
    settings = dataclasses.replace(TIGHT, predictor=predictor)
    result = solve(_rough_compression(), Stepping(n_steps=10), settings)
    assert result.state.load_factor == 1.0
    ratios = []
    for record in result.history:
        # The tangent predictor's iterate (the converged state at the new load, energy 0) comes first.
        first = 1 if predictor == "tangent" else 0
        assert len(record.energies) == len(record.residuals) and record.energies[first] == 1.0
        ratios += asymptotic_ratios(record.residuals[first:])
    assert len(ratios) >= 8
    assert 1.7 < min(ratios) and max(ratios) < 2.6, ratios
    # Rough ends carry a vertical reaction only in the mean; horizontal reactions cancel by symmetry.
    top = result.history[-1].boundary_forces["top"]
    np.testing.assert_allclose(result.history[-1].boundary_forces["bottom"], -top, atol=1e-10)


def test_uniaxial_stretch_with_sliding_boundaries():
    mesh = rectangle(2.0, 1.0, 2, 2, "Q8")
    stretch = 1.5
    conditions = [Dirichlet("left", 0), Dirichlet("bottom", 1), Dirichlet("right", 0, (stretch - 1) * 2.0)]
    result = solve(Problem(mesh, NeoHookean(MU, LAM), conditions), Stepping(n_steps=5), TIGHT)
    # Closed form: F = diag(a, b), sigma_yy = 0 <=> mu (b^2 - 1) + lam ln(ab) = 0.
    a = stretch
    b = fsolve(lambda b: MU * (b**2 - 1) + LAM * np.log(a * b), 1.0, xtol=1e-12)[0]
    P_xx = MU * (a - 1 / a) + LAM * np.log(a * b) / a
    fields = result.fields[-1]
    np.testing.assert_allclose(fields.F, np.broadcast_to(np.diag([a, b]), fields.F.shape), atol=1e-10)
    np.testing.assert_allclose(fields.P[:, 0, 0], P_xx, atol=1e-10)
    np.testing.assert_allclose(fields.P[:, [0, 1, 1], [1, 0, 1]], 0.0, atol=1e-10)
    np.testing.assert_allclose(result.history[-1].boundary_forces["right"], [P_xx * 1.0, 0.0], atol=1e-10)


@pytest.mark.parametrize("element", ["Q8", "T3", "T6"])
def test_follower_pressure_matches_closed_form(element):
    """Pressure p on the right side of a block sliding on left and bottom: sigma_xx = -p (current area)."""
    mesh = rectangle(1.0, 1.0, 3, 3, element)
    p = 0.4
    conditions = [Dirichlet("left", 0), Dirichlet("bottom", 1), Pressure("right", increment=p)]
    result = solve(Problem(mesh, NeoHookean(MU, LAM), conditions), Stepping(n_steps=4), TIGHT)

    def equations(ab):
        a, b = ab
        J = a * b
        return [(MU * (a**2 - 1) + LAM * np.log(J)) / J + p, (MU * (b**2 - 1) + LAM * np.log(J)) / J]

    a, b = fsolve(equations, [0.8, 1.1], xtol=1e-12)
    fields = result.fields[-1]
    np.testing.assert_allclose(fields.F, np.broadcast_to(np.diag([a, b]), fields.F.shape), atol=1e-10)
    np.testing.assert_allclose(fields.cauchy[:, 0, 0], -p, atol=1e-10)
    np.testing.assert_allclose(result.history[-1].mean_cauchy, [[-p, 0], [0, 0]], atol=1e-10)
    # The load stiffness is in the tangent: still quadratic convergence.
    ratios = [q for record in result.history for q in asymptotic_ratios(record.residuals)]
    assert ratios and 1.7 < min(ratios) and max(ratios) < 2.6, ratios


def test_isochoric_constraint_keeps_area_to_round_off():
    mesh = rectangle(1.0, 2.0, 2, 4, "Q8")
    conditions = [Dirichlet("left", 0), Dirichlet("bottom", 1), *isochoric_rectangle(mesh, axial_strain=0.1)]
    result = solve(Problem(mesh, NeoHookean(MU, LAM), conditions), Stepping(n_steps=10), TIGHT)
    assembler = Assembler(mesh)
    areas = np.array([assembler.current_area(f.displacement) for f in result.fields])
    assert len(areas) == 10
    np.testing.assert_allclose(areas, 2.0, rtol=1e-13, atol=0)
    u = result.state.displacement
    np.testing.assert_allclose(u[mesh.node_sets["top"], 1], -0.2, atol=1e-14)
    right = u[mesh.node_sets["right"], 0]
    np.testing.assert_allclose(right, 1.0 / 0.9 - 1.0, atol=1e-13)  # tied and moved out exactly
    np.testing.assert_allclose(result.fields[-1].F, np.broadcast_to(np.diag([1 / 0.9, 0.9]), (32, 2, 2)), atol=1e-12)


def _prestressed(p0=0.1, dp=0.05, pressures=("right", "top")):
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    sigma0 = -p0 * np.eye(2)
    material = Prestressed(NeoHookean(MU, LAM), sigma0)
    conditions = [Dirichlet("left", 0), Dirichlet("bottom", 1)]
    conditions += [Pressure(name, initial=p0, increment=dp if name == "top" else 0.0) for name in pressures]
    return Problem(mesh, material, tuple(conditions), initial_stress=sigma0)


def test_prestressed_reference_starts_in_equilibrium():
    result = solve(_prestressed(), Stepping(load_factors=(0.0, 0.5, 1.0)), TIGHT)
    assert result.initial_imbalance < 1e-15
    first = result.history[0]
    assert first.load_factor == 0.0 and first.iterations == 0 and first.residuals[0] < 1e-15
    np.testing.assert_allclose(first.mean_cauchy, -0.1 * np.eye(2), atol=1e-15)
    np.testing.assert_array_equal(result.fields[0].displacement, 0.0)
    np.testing.assert_allclose(result.history[-1].mean_cauchy, np.diag([-0.1, -0.15]), atol=1e-12)
    with pytest.raises(EquilibriumError, match="relative imbalance"):
        solve(_prestressed(pressures=("top",)), Stepping(n_steps=1))


class FragileMaterial:
    """Neo-Hookean that returns NaN when a trial F departs from the committed one by more than
    ``max_jump`` (like a REV that cannot take large increments), or when F_yy < ``floor``."""

    def __init__(self, max_jump=np.inf, floor=-np.inf):
        self.inner = NeoHookean(MU, LAM)
        self.max_jump, self.floor = max_jump, floor
        self.committed = None
        self.trial = None
        self.reverts = self.commits = 0

    def evaluate(self, F, tangent=True):
        if self.committed is None:
            self.committed = np.broadcast_to(np.eye(2), F.shape).copy()
        self.trial = F.copy()
        P, A = self.inner.evaluate(F, tangent)
        if np.abs(F - self.committed).max() > self.max_jump or F[:, 1, 1].min() < self.floor:
            P = np.full_like(P, np.nan)
        return P, A

    def commit(self):
        self.committed, self.commits = self.trial, self.commits + 1

    def revert(self):
        self.reverts += 1


def test_step_cutting_reverts_and_converges():
    problem = _rough_compression(nx=2, strain=0.2)
    fragile = FragileMaterial(max_jump=0.06)
    cut = solve(Problem(problem.mesh, fragile, problem.conditions), Stepping(n_steps=1, min_increment=1e-3), TIGHT)
    reference = solve(problem, Stepping(n_steps=8), TIGHT)
    assert cut.state.load_factor == 1.0
    assert sum(r.cuts for r in cut.history) >= 2 and fragile.reverts == sum(r.cuts for r in cut.history)
    assert fragile.commits == len(cut.history) > 1
    np.testing.assert_allclose(cut.state.displacement, reference.state.displacement, atol=1e-12)


def test_unrecoverable_failure_raises_with_last_state():
    problem = _rough_compression(nx=2, strain=0.2)
    fragile = FragileMaterial(floor=0.9)
    with pytest.raises(ConvergenceError, match="min_increment") as caught:
        solve(Problem(problem.mesh, fragile, problem.conditions), Stepping(n_steps=4, min_increment=1e-2), TIGHT)
    state, history = caught.value.last_state, caught.value.history
    assert isinstance(state, SolverState) and history
    assert state.load_factor == history[-1].load_factor < 0.5
    assert fragile.commits == len(history)
    # The last state is a converged one: F_yy above the floor everywhere.
    F = Assembler(problem.mesh).deformation_gradient(state.displacement)
    assert F[:, 1, 1].min() >= 0.9


@pytest.mark.parametrize(
    ("predictor", "strain", "n_steps", "resume_after"), [("dirichlet", 0.3, 3, 3), ("tangent", 0.6, 1, 1)]
)
def test_restart_from_state_is_bitwise_identical(predictor, strain, n_steps, resume_after):
    problem = _rough_compression(nx=3, strain=strain)
    stepping = Stepping(n_steps=n_steps, min_increment=1e-3)
    newton = NewtonSettings(predictor=predictor)
    states = []
    full = solve(problem, stepping, newton, on_step=lambda record, fields: states.append(fields.state))
    assert sum(r.cuts for r in full.history) >= 1  # the run cuts and grows: the state must carry that
    checkpoint = SolverState.from_arrays(states[resume_after - 1].to_arrays())
    resumed = solve(problem, stepping, newton, start=checkpoint)
    assert [r.step for r in resumed.history] == [r.step for r in full.history[resume_after:]]
    np.testing.assert_array_equal(resumed.state.displacement, full.state.displacement)
    for a, b in zip(resumed.history, full.history[resume_after:], strict=True):
        assert a.load_factor == b.load_factor and a.residuals == b.residuals and a.cuts == b.cuts


def test_extrapolating_predictor_and_line_search_converge_to_the_same_state():
    problem = _rough_compression(nx=2, strain=0.2)
    base = solve(problem, Stepping(n_steps=4), TIGHT)
    for settings in (
        NewtonSettings(residual_tolerance=1e-13, criterion="residual", predictor="extrapolate"),
        NewtonSettings(residual_tolerance=1e-13, criterion="residual", line_search=True),
    ):
        other = solve(problem, Stepping(n_steps=4), settings)
        np.testing.assert_allclose(other.state.displacement, base.state.displacement, atol=1e-12)
    extrapolated = solve(problem, Stepping(n_steps=4), NewtonSettings(predictor="extrapolate"))
    plain = solve(problem, Stepping(n_steps=4), NewtonSettings(predictor="dirichlet"))
    assert sum(r.iterations for r in extrapolated.history[1:]) < sum(r.iterations for r in plain.history[1:])


@pytest.mark.parametrize("predictor", ["dirichlet", "extrapolate", "nearer", "tangent"])
def test_one_evaluation_per_iterate(predictor):
    result = solve(_rough_compression(nx=2, strain=0.1), Stepping(n_steps=2), NewtonSettings(predictor=predictor))
    for record in result.history:
        assert record.evaluations == record.iterations + 1


def test_tangent_predictor_converges_to_the_same_state():
    problem = _rough_compression(nx=2, strain=0.2)
    base = solve(problem, Stepping(n_steps=4), dataclasses.replace(TIGHT, predictor="dirichlet"))
    settings = NewtonSettings(residual_tolerance=1e-13, criterion="residual", predictor="tangent")
    other = solve(problem, Stepping(n_steps=4), settings)
    np.testing.assert_allclose(other.state.displacement, base.state.displacement, atol=1e-12)


def test_extrapolating_predictor_takes_the_first_step_by_the_tangent():
    """No step before the first to extrapolate: its increment enters through the tangent, bit for bit."""
    problem = _rough_compression(nx=2, strain=0.1)
    tangent = solve(problem, Stepping(n_steps=2), NewtonSettings(predictor="tangent"))
    extrapolated = solve(problem, Stepping(n_steps=2), NewtonSettings(predictor="extrapolate"))
    assert extrapolated.history[0].residuals == tangent.history[0].residuals
    np.testing.assert_array_equal(extrapolated.fields[0].F, tangent.fields[0].F)
    assert extrapolated.history[1].residuals != tangent.history[1].residuals  # from the second, its own


def test_extrapolating_predictor_follows_only_an_easy_step():
    """After a step that was not easy (here: every step, easy_iterations = 0) the tangent predicts."""
    problem = _rough_compression(nx=2, strain=0.1)
    stepping = Stepping(n_steps=3, easy_iterations=0)
    tangent = solve(problem, stepping, NewtonSettings(predictor="tangent"))
    extrapolated = solve(problem, stepping, NewtonSettings(predictor="extrapolate"))
    assert [r.residuals for r in extrapolated.history] == [r.residuals for r in tangent.history]
    np.testing.assert_array_equal(extrapolated.state.displacement, tangent.state.displacement)


def test_extrapolating_predictor_moves_the_reactions_on_with_the_displacement():
    """A rigid platen (a tie: multipliers) pushed on a nearly linear block: the extrapolated first iterate of
    every step after the first balances to far below the tolerance, reactions included."""
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    conditions = (
        Dirichlet("bottom", 0), Dirichlet("bottom", 1), Tie("top", 1), Dirichlet("top-left", 1, -1e-4),
    )  # fmt: skip
    problem = Problem(mesh, SaintVenantKirchhoff(E=1.0, nu=0.3), conditions)
    result = solve(problem, Stepping(n_steps=4), NewtonSettings(predictor="extrapolate", criterion="residual"))
    assert np.abs(result.state.multipliers).max() > 0.0
    first_residuals = [record.residuals[0] for record in result.history[1:]]
    assert max(first_residuals) < 1e-4, first_residuals  # the platen force left behind: 0.18-0.35


def test_extrapolating_predictor_meets_a_constraint_not_linear_in_the_load():
    """An isochoric periodic pair (its right-hand side is not linear in lam): the extrapolated first iterate
    is put back on the constraint, so a step along a smooth path can converge with no correction at all."""
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    strain = 0.01
    conditions = (
        Dirichlet("bottom", 1, 0.0), Dirichlet("top", 1, -strain), Dirichlet("bottom-left", 0, 0.0),
        Periodic("left", "right", (IsochoricSide(strain, 1.0, 1.0, 1.0), 0.0)),
    )  # fmt: skip
    problem = Problem(mesh, NeoHookean(MU, LAM), conditions)
    settings = NewtonSettings(predictor="extrapolate", criterion="residual", residual_tolerance=2e-2)
    result = solve(problem, Stepping(n_steps=5), settings)
    assert result.history[1].iterations == 0  # off the constraint, every step takes a correction


@pytest.mark.parametrize("predictor", ["tangent", "extrapolate"])
def test_predictor_keeps_a_homogeneous_problem_homogeneous_from_the_first_iterate(predictor):
    mesh = rectangle(1.0, 1.0, 2, 2, element="Q8")
    seen = []

    class Recording(NeoHookean):
        def evaluate(self, F, tangent=True):
            seen.append(np.array(F))
            return super().evaluate(F, tangent)

    conditions = (Dirichlet("left", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.05))
    problem = Problem(mesh, Recording(mu=1.0, lam=2.0), conditions)
    solve(problem, Stepping(n_steps=3), NewtonSettings(predictor=predictor, criterion="residual"))
    # Every iterate after the predictor is homogeneous (to round-off): F the same at every Gauss point.
    for F in seen:
        assert np.abs(F - F[0]).max() < 1e-13


def test_tangent_on_demand_skips_the_converged_iterates_tangent():
    calls = []

    class Counting(NeoHookean):
        def evaluate(self, F, tangent=True):
            calls.append(tangent)
            return super().evaluate(F, tangent)

    mesh = rectangle(1.0, 1.0, 2, 2, element="Q8")
    conditions = (Dirichlet("left", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.05))
    problem = Problem(mesh, Counting(mu=1.0, lam=2.0), conditions)
    settings = NewtonSettings(criterion="residual", residual_tolerance=1e-10, tangent_on_demand=True)
    result = solve(problem, Stepping(n_steps=2), settings)
    for record in result.history:
        assert record.residuals[-1] <= 1e-10
    # The last evaluation of each step (the converged iterate) asked for no tangent.
    assert calls[-1] is False and calls.count(False) >= 2 * len(result.history)


def test_cuts_reach_min_increment_despite_round_off():
    # Load factors 0.8 -> 0.9 make an increment of 0.0999...; halved twice it must still count as 0.025.
    class FailsAfterEightSteps(FragileMaterial):
        def evaluate(self, F, tangent=True):
            P, A = super().evaluate(F, tangent)
            return (np.full_like(P, np.nan) if self.commits >= 8 else P), A

    problem = _rough_compression(nx=2, strain=0.05)
    material = FailsAfterEightSteps()
    with pytest.raises(ConvergenceError, match="min_increment"):
        solve(Problem(problem.mesh, material, problem.conditions), Stepping(n_steps=10, min_increment=0.025), TIGHT)
    # the step from 0.8 was tried at 0.1, 0.05 and 0.025 of the load (cut_factor 0.5): three reverts
    assert material.commits == 8 and material.reverts == 3, (material.commits, material.reverts)


def test_the_default_predictor_is_tangent_and_spares_the_rough_block_the_dirichlet_trouble():
    """The "dirichlet" predictor puts the whole platen displacement on the first element row: at 30 %
    rough compression in one step it inverts Gauss points and the step is cut; "tangent" is not."""
    assert NewtonSettings().predictor == "tangent"
    problem = _rough_compression(nx=4, strain=0.3)
    tangent = solve(problem, Stepping(n_steps=1), NewtonSettings())
    dirichlet = solve(problem, Stepping(n_steps=1), NewtonSettings(predictor="dirichlet"))
    assert tangent.history[0].cuts == 0 and len(tangent.history) == 1
    assert dirichlet.history[0].cuts >= 1
    assert sum(r.evaluations for r in tangent.history) < sum(r.evaluations for r in dirichlet.history)
    np.testing.assert_allclose(tangent.state.displacement, dirichlet.state.displacement, atol=1e-7)


def test_a_tolerance_below_round_off_converges_by_the_energy_test(caplog):
    """residual_tolerance 1e-18 cannot be met in double precision: each step ends converged by the
    energy test, with a warning, instead of being cut down to min_increment (as it was before)."""
    problem = _rough_compression(nx=4, strain=0.1)
    settings = NewtonSettings(residual_tolerance=1e-18, max_iterations=12, predictor="tangent")
    with caplog.at_level(logging.WARNING, logger="fem"):
        result = solve(problem, Stepping(n_steps=2), settings)
    assert result.state.load_factor == 1.0
    for record in result.history:
        assert record.cuts == 0 and record.iterations < 12
        assert 1e-18 < record.residuals[-1] < 1e-9 and record.energies[-1] <= settings.energy_tolerance
    assert "below the round-off floor" in caplog.text and "converged by the energy test" in caplog.text
    reference = solve(problem, Stepping(n_steps=2), TIGHT)
    np.testing.assert_allclose(result.state.displacement, reference.state.displacement, atol=1e-10)


def test_largest_step_keeps_every_entry_inside_the_radius():
    from fem.discretisation import largest_step

    offset = np.array([[[0.0, 0.002], [0.0, -0.004]]])
    slope = np.array([[[0.01, 0.0], [0.0, -0.01]]])
    s = largest_step(offset, slope, 0.005)
    assert s == pytest.approx(0.1)  # the yy entry reaches -0.005 at s = 0.1
    assert np.abs(offset + s * slope).max() <= 0.005 + 1e-15
    assert largest_step(offset, 0.001 * slope, 0.005) == 1.0  # the full step stays inside
    # An entry already outside (a predictor's) does not limit the step; the others still do.
    assert largest_step(
        np.array([[[0.01, 0.0], [0.0, 0.0]]]), np.array([[[0.1, 0.0], [0.0, 0.1]]]), 0.005
    ) == pytest.approx(0.05)


def test_trust_radius_bounds_every_correction_and_still_reaches_the_solution():
    """The solver wires the trust region into Newton: under a pressure load (no prescribed jump) no
    correction changes F by more than the radius, a step that needs more takes more iterates instead of
    failing (no cut), and it reaches the unlimited solve's answer."""
    asked = []

    class Recording(Prestressed):
        def evaluate(self, F, tangent=True):
            asked.append(np.array(F))
            return super().evaluate(F, tangent)

    base = _prestressed(p0=0.1, dp=0.6)
    problem = dataclasses.replace(base, material=Recording(NeoHookean(MU, LAM), base.initial_stress))
    free = solve(dataclasses.replace(base, material=Prestressed(NeoHookean(MU, LAM), base.initial_stress)),
                 Stepping(n_steps=1), TIGHT)  # fmt: skip
    needed = np.abs(free.fields[-1].F - np.eye(2)).max()
    radius = 0.3 * needed
    result = solve(problem, Stepping(n_steps=1, min_increment=1e-3), dataclasses.replace(TIGHT, trust_radius=radius))
    assert result.state.load_factor == 1.0 and sum(r.cuts for r in result.history) == 0
    moves = [np.abs(b - a).max() for a, b in pairwise(asked)]
    assert max(moves) <= radius * (1 + 1e-12) and np.abs(asked[-1] - np.eye(2)).max() > 3 * radius
    assert result.history[0].iterations > free.history[0].iterations
    np.testing.assert_allclose(result.state.displacement, free.state.displacement, atol=1e-10)


def test_trust_radius_is_validated():
    with pytest.raises(ValueError, match="trust_radius must be None or finite and > 0"):
        NewtonSettings(trust_radius=0.0)


def test_target_dF_sizes_the_next_increment_by_the_worst_gauss_point():
    """Stepping.target_dF: after each step the increment is capped so that, at the strain concentration
    just seen, no Gauss point is asked for more than target_dF; the solve still reaches its milestones.
    Without it (companion) the rough block's steps ask the corner points for several times as much."""
    from fem.assembly import Assembler

    problem = _rough_compression(nx=2, strain=0.2)
    settings = NewtonSettings(criterion="residual", residual_tolerance=1e-10)
    target = 0.01
    sized = solve(problem, Stepping(n_steps=4, target_dF=target), settings)
    plain = solve(problem, Stepping(n_steps=4), settings)
    gradient = Assembler(problem.mesh).deformation_gradient

    def largest_dF(result):
        F = [gradient(np.zeros((problem.mesh.n_nodes, 2)))] + [f.F for f in result.fields]
        return [float(np.abs(b - a).max()) for a, b in pairwise(F)]

    assert sized.state.load_factor == plain.state.load_factor == 1.0
    assert max(largest_dF(sized)[1:]) <= 1.3 * target  # the concentration drifts a little within a step
    assert max(largest_dF(plain)) > 3 * target
    assert len(sized.history) > len(plain.history)


def test_the_per_direction_residual_measures_each_direction_against_its_own_forces():
    from fem.discretisation import DIRECTION_SCALE_FLOOR, relative_residual

    f_int = np.array([1.0, 3.0, -1.0, -3.0])  # dof = 2 node + component: x forces 1/3 of the y ones
    free = np.array([0, 1, 3])
    r = np.array([0.01, 0.0, 0.0])  # all of the imbalance in x
    total = relative_residual(r, f_int, np.zeros(4))
    assert total == pytest.approx(0.01 / np.sqrt(20))
    assert relative_residual(r, f_int, np.zeros(4), free) == pytest.approx(0.01 / np.sqrt(2))
    # A direction carrying (almost) no force is measured against a fraction of the total, not its round-off.
    unloaded = np.array([1e-17, 3.0, -1e-17, -3.0])
    expected = 0.01 / (DIRECTION_SCALE_FLOOR * np.sqrt(18))
    assert relative_residual(r, unloaded, np.zeros(4), free) == pytest.approx(expected)
    with pytest.raises(SettingsError, match="residual_norm"):
        NewtonSettings(residual_norm="max")


class _TwiceTooStiff:
    """A NeoHookean whose tangent is twice its own: Newton converges linearly (about 1/2 per iterate)."""

    def __init__(self):
        self.inner = NeoHookean(1.0, 2.0)

    def evaluate(self, F, tangent=True):
        P, A = self.inner.evaluate(F, tangent)
        return P, None if A is None else 2.0 * A

    def commit(self):
        self.inner.commit()

    def revert(self):
        self.inner.revert()


def test_a_per_direction_tolerance_holds_the_lightly_loaded_direction_too():
    """Axial compression under a small lateral pressure: the total norm is met while the lateral
    imbalance, relative to the lateral forces, is still ten times the tolerance; the per-direction norm
    iterates on until it is met (the drained biaxial tests' lateral stress, fem/settings.py)."""
    mesh = rectangle(1.0, 1.0, 2, 2, "Q8")
    conditions = [Dirichlet("bottom", 1), Dirichlet("left", 0), Dirichlet("top", 1, -0.03), Pressure("right", 0.01)]
    runs = {}
    for norm in ("total", "per_direction"):
        settings = NewtonSettings(residual_tolerance=1e-3, criterion="residual", residual_norm=norm, max_iterations=40)
        runs[norm] = solve(Problem(mesh, _TwiceTooStiff(), conditions), Stepping(n_steps=1), settings).history[-1]
    total, per_direction = runs["total"], runs["per_direction"]
    assert total.residuals[-1] <= 1e-3 and per_direction.residuals[-1] <= 1e-3
    # The same iterates, measured ten times stricter (the lateral forces are below the scale floor) ...
    np.testing.assert_allclose(per_direction.residuals[1:7], 10 * np.array(total.residuals[1:7]), rtol=1e-9)
    # ... so three more halvings of the imbalance (2^3 ~ 10).
    assert per_direction.iterations == total.iterations + 4
