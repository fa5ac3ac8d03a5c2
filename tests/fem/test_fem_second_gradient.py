"""The local second-gradient regularisation without DEM: settings, the softening law's tangent, the plain
path untouched, the patch test, the mixed element's tangent against finite differences of its residual, a
planted sign error caught, restart, and the one-dimensional band width against its analytical value."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem import check_tangent
from fem.assembly import Assembler
from fem.boundary import Dirichlet
from fem.discretisation import Discretisation
from fem.errors import ConvergenceError, SettingsError
from fem.localisation import band_width
from fem.materials import AxialSoftening, NeoHookean
from fem.mesh import gauss_points, rectangle
from fem.observer import IterateEvaluated, LinearSolve, Recording
from fem.second_gradient import MicroGradient, Regularisation
from fem.solver import NewtonSettings, Problem, SolverState, Stepping, solve
from tests.fem.helpers import distorted_rectangle

# The bar: E = 1, a peak near 1.1e-3, linear softening H = -E / 50 (|H| << E: the loading zone is close to
# 2 pi l), internal length l = 0.04 (band about 0.24), length 0.4, one element across.
E, YIELD, H, TRANSITION, LATERAL = 1.0, 1e-3, -0.02, 2e-4, 0.5
LENGTH, THICKNESS, ELL = 0.4, 0.02, 0.04
MODULUS = abs(H) * ELL**2
ELONGATION = 4e-3  # about 3.5 x the peak elongation: every band point ends on the straight branch


def loading_zone(modulus: float = MODULUS) -> float:
    """2 b = (2 / k) (pi - atan sqrt(|H| / E)), k = sqrt(|H| / D): the 1D bar's loading zone with elastic
    unloading outside it (docs/theory/second-gradient.md)."""
    return 2 * np.sqrt(modulus / abs(H)) * (np.pi - np.arctan(np.sqrt(abs(H) / E)))


def bar_problem(n: int, regularisation: Regularisation, element: str = "Q8") -> Problem:
    """A strip of n elements pulled along x by ELONGATION (lam = 1), yield stress weakened by 2 % in a
    smooth bump at the middle (the imperfection that puts the band there)."""
    mesh = rectangle(LENGTH, THICKNESS, n, 1, element)
    x = gauss_points(mesh)[:, 0]
    weakness = 1 - 0.02 * np.exp(-(((x - LENGTH / 2) / 0.05) ** 2))
    material = AxialSoftening(E, YIELD, H, TRANSITION, LATERAL, weakness=weakness)
    conditions = (Dirichlet("left", 0, 0.0), Dirichlet("right", 0, ELONGATION), Dirichlet("bottom-left", 1, 0.0))
    return Problem(mesh, material, conditions, regularisation=regularisation)


NEWTON = NewtonSettings(residual_tolerance=1e-9, criterion="residual", max_iterations=30)


REGULARISED = Regularisation("second-gradient", MODULUS)


def bar_band(n: int, regularisation: Regularisation = REGULARISED, min_increment: float = 1e-4):
    """(band width, final force) of the bar: the width from the increment of v_00 at the corner nodes of
    the bottom side over the last 4 of 40 steps (fem.localisation's rule)."""
    problem = bar_problem(n, regularisation)
    result = solve(problem, Stepping(n_steps=40, min_increment=min_increment), NEWTON)
    field = MicroGradient(problem.mesh, Assembler(problem.mesh), MODULUS)
    x = problem.mesh.nodes[field.corners]
    bottom = x[:, 1] == 0.0
    before, after = (f.state.micro_gradient.reshape(-1, 2, 2)[:, 0, 0] for f in result.fields[-5::4])
    return band_width(x[bottom, 0], (after - before)[bottom]), result.history[-1].boundary_forces["right"][0]


def test_bad_settings_are_refused_with_one_line():
    for kind, modulus, penalty in (
        ("gradient", 1.0, 0.0), ("second-gradient", 0.0, 0.0), ("second-gradient", -1.0, 0.0), ("none", -1.0, 0.0),
        ("second-gradient", 1.0, -1.0), ("second-gradient", 1.0, float("inf")),
    ):  # fmt: skip
        with pytest.raises(SettingsError, match="regularisation") as error:
            Regularisation(kind, modulus, penalty)
        assert "\n" not in str(error.value)
    with pytest.raises(SettingsError, match="modulus"):
        Regularisation("second-gradient", float("nan"))
    problem = Problem(
        rectangle(1, 1, 2, 2, "Q4"), NeoHookean(1, 1), (), regularisation=Regularisation("second-gradient", 1)
    )
    with pytest.raises(SettingsError, match="quadratic element"):
        Discretisation(problem)
    assert Regularisation("second-gradient", 0.08).internal_length(-2.0) == pytest.approx(0.2)
    assert Regularisation("second-gradient", 0.08).band_width(-2.0) == pytest.approx(0.4 * np.pi)


def test_softening_law_tangent_on_every_branch():
    material = AxialSoftening(E, YIELD, H, TRANSITION, LATERAL)
    F = np.eye(2) + np.array([[[e, 0.01], [-0.02, 0.005]] for e in (5e-4, 1.05e-3, 1.15e-3, 3e-3)])
    assert check_tangent(material, F, step=1e-8).passed(1e-6)
    material.evaluate(np.eye(2)[None] + [[[4e-3, 0], [0, 0]]])
    material.commit()
    unloading = check_tangent(material, np.eye(2)[None] + [[[2e-3, 0.01], [0, 0]]], step=1e-8)
    assert unloading.passed(1e-6) and unloading.material[0, 0, 0, 0, 0] == E


def _solve_stretch(regularisation: Regularisation, mesh=None):
    mesh = mesh if mesh is not None else distorted_rectangle("Q8", 3, 3)
    conditions = (Dirichlet("left", 0), Dirichlet("bottom", 1), Dirichlet("right", 0, 0.05), Dirichlet("top", 1, -0.02))
    problem = Problem(mesh, NeoHookean(1.0, 2.0), conditions, regularisation=regularisation)
    return problem, solve(problem, Stepping(n_steps=2))


def test_none_is_the_plain_element():
    plain_problem, plain = _solve_stretch(Regularisation())
    _, none = _solve_stretch(Regularisation("none", modulus=3.0))
    disc = Discretisation(plain_problem)
    assert disc.unknowns.free is disc.bc.free and disc.unknowns.C is disc.bc.C and disc.field is None
    assert np.array_equal(plain.state.displacement, none.state.displacement)
    assert set(plain.state.to_arrays()) == {
        "displacement", "load_factor", "step", "increment", "milestone", "multipliers", "previous_displacement",
        "previous_increment", "previous_multipliers", "extrapolation_leads",
    }  # fmt: skip
    assert [h.residuals for h in plain.history] == [h.residuals for h in none.history]


@pytest.mark.parametrize("element", ["Q8", "Q9", "T6"])
def test_patch_homogeneous_field_equals_the_plain_element(element):
    mesh = distorted_rectangle(element, 3, 3)
    _, plain = _solve_stretch(Regularisation(), mesh)
    _, regular = _solve_stretch(Regularisation("second-gradient", 0.3, penalty=0.7), mesh)
    u_plain, u = plain.state.displacement, regular.state.displacement
    assert np.abs(u - u_plain).max() <= 1e-12 * np.abs(u_plain).max()
    F = plain.fields[-1].F[0]
    v = regular.state.micro_gradient.reshape(-1, 2, 2)
    assert np.abs(v - (F - np.eye(2))).max() <= 1e-11  # v = Grad u, uniform: no double stress
    n_link = 4 * mesh.n_elements
    assert np.abs(regular.state.multipliers[-n_link:]).max() <= 1e-10  # the link carries no force
    for name in ("left", "right", "top", "bottom"):
        reaction = plain.history[-1].boundary_forces[name]
        assert np.allclose(regular.history[-1].boundary_forces[name], reaction, rtol=0, atol=1e-11)


def _operator_error(field_of, element: str = "Q8") -> float:
    """max |K_ff - dR/dz| / max |dR/dz| of the mixed element at a random state (R the free forces, K the
    tangent; field_of: the Regularisation whose field is checked)."""
    mesh = distorted_rectangle(element, 2, 2)
    problem = Problem(
        mesh, NeoHookean(1.0, 2.0), (Dirichlet("left", 0), Dirichlet("bottom", 1)), regularisation=field_of
    )
    disc = Discretisation(problem)
    layout = disc.unknowns
    rng = np.random.default_rng(3)
    z = 0.02 * (rng.random(layout.n) - 0.5)
    mu = rng.random(layout.n_constraints)
    iterate = disc.residual(z, mu, 1.0, tangent=True)
    K = disc.tangent(iterate)[layout.free][:, layout.free].toarray()
    numeric = np.empty_like(K)
    step = 1e-7
    for j, unknown in enumerate(layout.free):
        plus, minus = z.copy(), z.copy()
        plus[unknown] += step
        minus[unknown] -= step
        numeric[:, j] = (
            disc.residual(plus, mu, 1.0, False).data.R_free - disc.residual(minus, mu, 1.0, False).data.R_free
        ) / (2 * step)
    return float(np.abs(K - numeric).max() / np.abs(numeric).max())


class _FlippedStiffness(MicroGradient):
    """A planted error: the tangent block on v with the wrong sign, the forces right."""

    def stiffness(self):
        return -super().stiffness()


class _Planted(Regularisation):
    def field(self, mesh, assembler):
        return _FlippedStiffness(mesh, assembler, self.modulus)


class _NegativeModulus(Regularisation):
    """A planted error in both the forces and the block: the double stress with the wrong sign."""

    def field(self, mesh, assembler):
        return MicroGradient(mesh, assembler, -self.modulus)


@pytest.mark.parametrize("element", ["Q8", "T6"])
def test_mixed_tangent_matches_finite_differences(element):
    assert _operator_error(Regularisation("second-gradient", 0.5), element) < 1e-6
    assert _operator_error(Regularisation("second-gradient", 0.5, penalty=2.0), element) < 1e-6


def test_planted_sign_error_in_the_stiffness_fails():
    assert _operator_error(_Planted("second-gradient", 0.5)) > 1e-2
    # Consistent but wrong (forces and block flipped): the bar no longer gives the analytical band.
    try:
        width, _ = bar_band(128, _NegativeModulus("second-gradient", MODULUS), min_increment=0.02)
    except (ConvergenceError, SettingsError):
        return
    assert abs(width / loading_zone() - 1) > 0.05


def test_bar_band_width_against_the_analytical_loading_zone():
    coarse, force_coarse = bar_band(32)
    middle, force_middle = bar_band(64)
    fine, force_fine = bar_band(128)
    exact = loading_zone()
    assert abs(fine / exact - 1) < 0.05
    assert abs(fine / exact - 1) < abs(middle / exact - 1) < abs(coarse / exact - 1)  # it converges
    assert abs(force_fine - force_middle) < abs(force_middle - force_coarse)
    # Without the regularisation the band is the mesh's: the finest mesh's loading zone is a few elements.
    plain = solve(bar_problem(64, Regularisation()), Stepping(n_steps=40), NEWTON)
    x = gauss_points(bar_problem(64, Regularisation()).mesh)[:, 0]
    strain = [f.F[:, 0, 0] for f in plain.fields[-5::4]]
    assert band_width(x, strain[1] - strain[0]) < 0.3 * exact


def test_restart_trust_region_and_observer_with_the_regularisation():
    """A restart from the checkpoint arrays continues bitwise; the trust region, the line search and an
    observer run with the extra unknowns."""
    mesh = rectangle(1.0, 2.0, 2, 4, "Q8")
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 0, 0.2), Dirichlet("top", 1, -0.05))
    problem = Problem(mesh, NeoHookean(1.0, 2.0), conditions, regularisation=Regularisation("second-gradient", 0.05))
    settings = NewtonSettings(trust_radius=0.05, line_search=True)
    whole = solve(problem, Stepping(n_steps=4), settings)
    arrays = whole.fields[1].state.to_arrays()
    assert len(arrays["micro_gradient"]) == 4 * 15 and len(arrays["multipliers"]) == 4 * mesh.n_elements
    events = Recording()
    resumed = solve(problem, Stepping(n_steps=4), settings, start=SolverState.from_arrays(arrays), observer=events)
    assert np.array_equal(resumed.state.displacement, whole.state.displacement)
    assert np.array_equal(resumed.state.micro_gradient, whole.state.micro_gradient)
    assert events.of(IterateEvaluated) and events.of(LinearSolve)
    with pytest.raises(SettingsError, match="micro_gradient"):
        solve(problem, Stepping(n_steps=4), start=SolverState(np.zeros((mesh.n_nodes, 2)), multipliers=np.zeros(4 * 8)))


def test_case_section_refuses_bad_values_and_reaches_the_problem():
    """[regularisation] of a case file: bad values refused with one line, D = modulus x sigma0 in the Problem."""
    from cases import build
    from cases.config import find_case, load_case
    from cases.errors import CaseError

    path = find_case("oedometer")
    for overrides in (
        ["regularisation.kind=gradient"],
        ["regularisation.kind=second-gradient"],
        ["regularisation.kind=second-gradient", "regularisation.modulus=-1e-3"],
        ["regularisation.modulus=nan"],
        ["regularisation.kind=second-gradient", "regularisation.modulus=1e-3", "regularisation.penalty=-1"],
    ):
        with pytest.raises(CaseError, match="regularisation") as error:
            load_case(path, overrides=overrides)
        assert "\n" not in str(error.value)
    chosen = ["regularisation.kind=second-gradient", "regularisation.modulus=2e-3", "regularisation.penalty=5"]
    case = load_case(path, overrides=chosen)
    problem = build.problem(case, NeoHookean(1.0, 2.0))
    assert problem.regularisation == Regularisation("second-gradient", 2e-3 * case.sigma0, 5 * case.sigma0)
    linear = load_case(
        path, overrides=["regularisation.kind=second-gradient", "regularisation.modulus=2e-3", "mesh.element=Q4"]
    )
    with pytest.raises(CaseError, match=r"regularisation: .*Q4"):
        build.problem(linear, NeoHookean(1.0, 2.0))
    assert build.problem(load_case(path), NeoHookean(1.0, 2.0)).regularisation == Regularisation()


def plate_problem(n: int, rows: int, distortion: float, regularisation: Regularisation) -> Problem:
    """The bar's law on a LENGTH x 0.1 plate of n x rows Q8 whose interior corners are moved at random by up
    to +-distortion/2 element sizes (mid-side nodes kept in the middle: straight edges)."""
    mesh = rectangle(LENGTH, 0.1, n, rows, "Q8")
    sides = np.concatenate([mesh.node_sets[s] for s in ("left", "right", "bottom", "top")])
    interior = np.setdiff1d(mesh.elements[:, :4], sides)
    nodes = mesh.nodes.copy()
    nodes[interior] += distortion * LENGTH / n * (np.random.default_rng(0).random((interior.size, 2)) - 0.5)
    for middle, (a, b) in zip(range(4, 8), ((0, 1), (1, 2), (2, 3), (3, 0)), strict=True):
        nodes[mesh.elements[:, middle]] = 0.5 * (nodes[mesh.elements[:, a]] + nodes[mesh.elements[:, b]])
    problem = bar_problem(n, regularisation)
    mesh = dataclasses.replace(mesh, nodes=nodes)
    x = gauss_points(mesh)[:, 0]
    material = AxialSoftening(E, YIELD, H, TRANSITION, LATERAL, weakness=1 - 0.02 * np.exp(-(((x - 0.2) / 0.05) ** 2)))
    return dataclasses.replace(problem, mesh=mesh, material=material)


def column_band(problem: Problem, n: int) -> tuple[float, float]:
    """(band width, final force per unit height): element means of the axial strain increment over the last 4
    of 40 steps, averaged over each of the n element columns (fem.localisation's rule on them)."""
    result = solve(problem, Stepping(n_steps=40), NEWTON)
    mesh = problem.mesh
    before, after = (f.F[:, 0, 0].reshape(mesh.n_elements, -1).mean(1) for f in result.fields[-5::4])
    column = np.floor(mesh.nodes[mesh.elements[:, :4]].mean(1)[:, 0] / (LENGTH / n)).astype(int)
    increment = np.bincount(column, after - before) / np.bincount(column)
    force = result.history[-1].boundary_forces["right"][0] / np.ptp(mesh.nodes[:, 1])
    return band_width((np.arange(n) + 0.5) * LENGTH / n, increment), force


def test_augmented_link_gives_the_loading_zone_on_distorted_plates():
    """With the penalty (5 |H|) the Gauss points of a band's elements do not split: the strip and a distorted
    plate of 32 elements along (19 across the band) give the analytical width within 5 % and the same force;
    without it the distorted plate's band is the split one, over 20 % short."""
    augmented = Regularisation("second-gradient", MODULUS, penalty=5 * abs(H))
    strip_width, strip_force = column_band(bar_problem(32, augmented), 32)
    plate_width, plate_force = column_band(plate_problem(32, 4, 0.4, augmented), 32)
    exact = loading_zone()
    assert abs(strip_width / exact - 1) < 0.05 and abs(plate_width / exact - 1) < 0.05
    assert abs(plate_force / strip_force - 1) < 0.01
    split_width, _ = column_band(plate_problem(32, 4, 0.4, REGULARISED), 32)
    assert split_width / exact - 1 < -0.2


@pytest.mark.parametrize("element", ["T6", "Q9"])
def test_augmented_link_gives_the_loading_zone_on_the_other_quadratic_elements(element):
    augmented = Regularisation("second-gradient", MODULUS, penalty=5 * abs(H))
    width, _ = column_band(bar_problem(32, augmented, element), 32)
    assert abs(width / loading_zone() - 1) < 0.05
