"""Wall time per load step of the second-gradient element against the plain element on the same mesh.

A plane-strain Neo-Hookean block (bottom held, top pressed down by 5 %, sides free) on Q8 meshes of
2x4 to 16x32 elements, the same steps solved plain and regularised (D = 1e-3 mu L^2, penalty mu). Prints, per mesh:
the unknowns and constraint rows of each, the mean wall time of a step (Newton iterations included) and
the ratio regularised / plain; then the same for a one-dimensional softening bar past its peak (the
strip of tests/fem/test_fem_second_gradient.py, 64 elements). The material here costs next to nothing:
with DEM REVs, whose runs dominate a step, the ratio of a whole step is far closer to 1.

    python3 bench/bench_second_gradient.py [--quick]
    python3 bench/bench_second_gradient.py --plates   # the band's width on regular and distorted plates
"""

from __future__ import annotations

import dataclasses
import itertools
import sys

import numpy as np

from fem.boundary import Dirichlet
from fem.discretisation import Discretisation
from fem.localisation import band_width
from fem.materials import AxialSoftening, NeoHookean
from fem.mesh import gauss_points, rectangle
from fem.second_gradient import Regularisation
from fem.solver import NewtonSettings, Problem, Stepping, solve

STEPS = 5


def block(nx: int, regularisation: Regularisation) -> Problem:
    mesh = rectangle(1.0, 2.0, nx, 2 * nx, "Q8")
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.1))
    return Problem(mesh, NeoHookean(1.0, 2.0), conditions, regularisation=regularisation)


def softening_bar(n: int, regularisation: Regularisation, ny: int = 1, distortion: float = 0.0) -> Problem:
    """The softening strip (0.4 x 0.02, one element across), or with ``ny`` a 0.4 x 0.1 plate whose interior
    corner nodes are moved at random by up to +-distortion/2 element sizes (edges kept straight)."""
    mesh = rectangle(0.4, 0.02 if ny == 1 else 0.1, n, ny, "Q8")
    if distortion:
        mesh = _distorted(mesh, distortion * 0.4 / n)
    x = gauss_points(mesh)[:, 0]
    weakness = 1 - 0.02 * np.exp(-(((x - 0.2) / 0.05) ** 2))
    material = AxialSoftening(1.0, 1e-3, -0.02, 2e-4, 0.5, weakness=weakness)
    conditions = (Dirichlet("left", 0, 0.0), Dirichlet("right", 0, 4e-3), Dirichlet("bottom-left", 1, 0.0))
    return Problem(mesh, material, conditions, regularisation=regularisation)


def _distorted(mesh, amplitude: float):
    """The Q8 mesh with its interior corners moved by amplitude x U(-1/2, 1/2), mid-side nodes re-centred."""
    sides = np.concatenate([mesh.node_sets[s] for s in ("left", "right", "bottom", "top")])
    interior = np.setdiff1d(mesh.elements[:, :4], sides)
    nodes = mesh.nodes.copy()
    nodes[interior] += amplitude * (np.random.default_rng(0).random((interior.size, 2)) - 0.5)
    for middle, (a, b) in zip(range(4, 8), ((0, 1), (1, 2), (2, 3), (3, 0)), strict=True):
        nodes[mesh.elements[:, middle]] = 0.5 * (nodes[mesh.elements[:, a]] + nodes[mesh.elements[:, b]])
    return dataclasses.replace(mesh, nodes=nodes)


def plate_widths() -> None:
    """The loading zone of the strip and of regular and distorted plates (element means of the axial strain
    increment over the last 4 of 40 steps, binned by element column) against the 1D analytical 0.2401,
    with the multipliers alone and with the augmented link (penalty 0.1 = 5 |H|)."""
    newton = NewtonSettings(residual_tolerance=1e-9, criterion="residual", max_iterations=30)
    plates = ((32, 1, 0.0), (64, 1, 0.0), (32, 4, 0.0), (32, 4, 0.4), (64, 8, 0.4))
    for (n, ny, distortion), penalty in itertools.product(plates, (0.0, 0.1)):
        problem = softening_bar(n, Regularisation("second-gradient", 0.02 * 0.04**2, penalty), ny, distortion)
        result = solve(problem, Stepping(n_steps=40), newton)
        mesh = problem.mesh
        strain = [f.F[:, 0, 0].reshape(mesh.n_elements, -1).mean(1) for f in result.fields[-5::4]]
        column = np.floor(mesh.nodes[mesh.elements[:, :4]].mean(1)[:, 0] / (0.4 / n)).astype(int)
        mean = np.bincount(column, strain[1] - strain[0]) / np.bincount(column)
        width = band_width((np.arange(n) + 0.5) * 0.4 / n, mean)
        force = result.history[-1].boundary_forces["right"][0] / np.ptp(mesh.nodes[:, 1])
        print(f"{n:3d} x {ny} Q8, distortion {distortion:.1f}, penalty {penalty:.1f}: width {width:.4f} "
              f"({width / 0.2401 - 1:+.1%}), final force per unit height {force:.3e}")  # fmt: skip


def per_step(problem: Problem, stepping: Stepping, newton: NewtonSettings) -> tuple[float, int]:
    """Mean wall time of a step and the Newton iterations of the solve."""
    result = solve(problem, stepping, newton)
    return float(np.mean([r.wall_time for r in result.history])), sum(r.iterations for r in result.history)


def sizes(problem: Problem) -> str:
    layout = Discretisation(problem).unknowns
    return f"{layout.n:6d} unknowns {layout.n_constraints:5d} rows"


def main(argv: list[str]) -> None:
    if "--plates" in argv:
        plate_widths()
        return
    quick = "--quick" in argv
    print(f"{'mesh':>8} {'plain':>28} {'second gradient':>28} {'plain s/step':>13} {'sg s/step':>10} {'ratio':>6}")
    for nx in (2, 4) if quick else (2, 4, 8, 16):
        plain, regular = block(nx, Regularisation()), block(nx, Regularisation("second-gradient", 1e-3, penalty=1.0))
        t_plain, n_plain = per_step(plain, Stepping(n_steps=STEPS), NewtonSettings())
        t_regular, n_regular = per_step(regular, Stepping(n_steps=STEPS), NewtonSettings())
        name = f"{nx}x{2 * nx}"
        print(f"{name:>8} {sizes(plain):>28} {sizes(regular):>28} {t_plain:13.4f} {t_regular:10.4f} "
              f"{t_regular / t_plain:6.2f}  (iterations {n_plain}, {n_regular})")  # fmt: skip
    newton = NewtonSettings(residual_tolerance=1e-9, criterion="residual", max_iterations=30)
    plain = softening_bar(64, Regularisation())
    regular = softening_bar(64, Regularisation("second-gradient", 0.02 * 0.04**2, penalty=0.1))
    t_plain, n_plain = per_step(plain, Stepping(n_steps=40), newton)
    t_regular, n_regular = per_step(regular, Stepping(n_steps=40), newton)
    print(f"softening bar, 64 Q8, 40 steps to 3.5 x the peak elongation: plain {t_plain:.4f} s a step "
          f"({n_plain} iterations), second gradient {t_regular:.4f} s ({n_regular}); ratio per step "
          f"{t_regular / t_plain:.2f}, per iteration {(t_regular / n_regular) / (t_plain / n_plain):.2f}")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
