"""Assembly + solve time per Newton iteration of fem with a Neo-Hookean material, 10^2 .. 10^5 Q8 elements.

Prints, per size: setup (geometry and sparsity pattern, once per mesh), material evaluation, internal
force + tangent assembly, sparse direct solve, and the assembly cost per element relative to 10^2
elements (close to 1 means linear growth).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from fem.assembly import Assembler
from fem.boundary import Dirichlet
from fem.discretisation import Discretisation
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.solver import Problem


def one_iteration(n_side: int) -> dict[str, float]:
    mesh = rectangle(1.0, 1.0, n_side, n_side, "Q8")
    conditions = (Dirichlet("bottom", 0), Dirichlet("bottom", 1), Dirichlet("top", 1, -0.001))
    started = time.perf_counter()
    disc = Discretisation(Problem(mesh, NeoHookean(1.0, 2.0), conditions))
    setup = time.perf_counter() - started
    assembler: Assembler = disc.assembler
    u = np.zeros(assembler.n_dofs)
    u[disc.bc.fixed] = disc.bc.prescribed(1.0)[disc.bc.fixed]
    times = {"elements": mesh.n_elements, "setup": setup}
    started = time.perf_counter()
    F = assembler.deformation_gradient(u.reshape(-1, 2))
    P, A = disc.problem.material.evaluate(F)
    times["material"] = time.perf_counter() - started
    started = time.perf_counter()
    f_int = assembler.internal_force(P)
    K = assembler.stiffness(A)
    times["assembly"] = time.perf_counter() - started
    started = time.perf_counter()
    disc.solve_linear(K, f_int[disc.bc.free], np.zeros(0))
    times["solve"] = time.perf_counter() - started
    return times


def main() -> None:
    sizes = [int(a) for a in sys.argv[1:]] or [10, 32, 100, 316]
    columns = ("elements", "setup s", "material s", "assembly s", "solve s", "assembly/el ratio")
    print(" ".join(f"{name:>{width}}" for name, width in zip(columns, (9, 9, 11, 11, 9, 18), strict=True)))
    base = None
    for n_side in sizes:
        t = one_iteration(n_side)
        per_element = t["assembly"] / t["elements"]
        base = base or per_element
        print(
            f"{t['elements']:>9d} {t['setup']:>9.3f} {t['material']:>11.3f} {t['assembly']:>11.3f} "
            f"{t['solve']:>9.3f} {per_element / base:>18.2f}"
        )


if __name__ == "__main__":
    main()
