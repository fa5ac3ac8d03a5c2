"""The problem on DOFs: residual and tangent of u and the load factor, the constrained linear solve.

No stepping and no Newton logic here. Unknowns of Newton: the free unknowns x = z[free] (n_free,) and the
Lagrange multipliers mu (n_constraints,) of ties and linear constraints; the Dirichlet DOFs of a step are
held in the step's template vector (``Discretisation.system``). The unknown vector z is the displacement u
(n_dofs,), followed with a second-gradient regularisation by the micro-gradient v, whose weak link to
Grad u adds constraint rows and multipliers (fem.unknowns, fem.second_gradient).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy import ndarray

from .assembly import Assembler, det2, pressure_force, pressure_stiffness, traction_force, traction_stiffness
from .boundary import CompiledConditions, compile_conditions
from .errors import AttemptFailed, MaterialError, MaterialFailure, SettingsError
from .iterates import Evaluation, Iterate, Linearisation
from .measures import DIRECTION_SCALE_FLOOR, largest_step, relative_residual
from .mesh import gauss_points
from .newton import NewtonSystem
from .problem import Problem
from .protocol import forget_tangent
from .settings import RESIDUAL_NORMS
from .stabilisation import Stabilisation
from .unknowns import Unknowns

logger = logging.getLogger(__name__)

__all__ = ["DIRECTION_SCALE_FLOOR", "Discretisation", "Prediction", "largest_step", "relative_residual"]

# Constraint equations are linear: after one Newton correction they hold to round-off.
CONSTRAINT_TOLERANCE = 1e-10
LU_PIVOT_THRESHOLD = 0.1


@dataclass(frozen=True)
class Prediction:
    """The tangent predictor's result: the moved displacement u (n_dofs,) and multipliers mu, the predictor's
    iterate (the converged state at the new load factor), its operator and response du (n_free,) to the
    prescribed jump, the step length taken along it, and a stabilised attempt's springs (else None)."""

    u: ndarray
    mu: ndarray
    iterate: Iterate
    operator: sp.csr_matrix
    response: ndarray
    step_length: float
    springs: Stabilisation | None


class Discretisation:
    """Residual, tangent and constrained linear solves of one Problem (public: benchmarks, custom Newton).

    ``evaluations`` counts material evaluations. Every method that evaluates the material raises
    ``AttemptFailed`` on an unusable response (det F <= 0, MaterialFailure, NaN/inf) and ``MaterialError``
    on a broken protocol (wrong shapes).
    """

    def __init__(self, problem: Problem, residual_norm: str = "total"):
        if residual_norm not in RESIDUAL_NORMS:
            raise SettingsError(f"residual_norm = {residual_norm!r}: expected one of {RESIDUAL_NORMS}")
        self.problem = problem
        self.mesh = problem.mesh
        self.assembler = Assembler(problem.mesh)
        self.bc: CompiledConditions = compile_conditions(problem.mesh, problem.conditions)
        self.field = problem.regularisation.field(problem.mesh, self.assembler)
        self.unknowns = Unknowns.of(self.bc, self.field)
        # The constraint columns of the free and fixed unknowns (with a field: the weak link's rows too).
        self.C_free = self.unknowns.C_free
        self.C_fixed = self.unknowns.C_fixed
        self.X_gauss = gauss_points(problem.mesh) if problem.body_force is not None else None
        self.evaluations = 0
        # The plain pattern is structurally symmetric (even when the DEM tangent is not): minimum degree on
        # A^T + A with preference for diagonal pivots is 3-6x faster than SuperLU's default there; the
        # threshold still lets it pivot off the zero diagonal of the multiplier block. With the weak link's
        # 4 multipliers per element that ordering filled 13x more than COLAMD's (a 64-element strip: 0.23 s
        # against 0.01 s a factorisation).
        self._ordering = (
            {"permc_spec": "MMD_AT_PLUS_A", "options": {"SymmetricMode": True}}
            if self.field is None
            else {"permc_spec": "COLAMD"}
        )
        # The DOF of each free entry, for the per-direction residual norm (None: the total norm).
        self._directions = self.bc.free if residual_norm == "per_direction" else None

    def relative_residual(self, r: ndarray, f_int: ndarray, f_ext: ndarray) -> float:
        """The relative residual of free-DOF forces r in this discretisation's norm (NewtonSettings.residual_norm);
        of their displacement part only (the forces on v hold with the constraints: ``Unknowns.auxiliary_hold``)."""
        n_u = self.unknowns.n_u
        return relative_residual(r[: self.unknowns.n_free_u], f_int[:n_u], f_ext[:n_u], self._directions)

    def evaluate(self, u: ndarray, tangent: bool) -> Evaluation:
        """Material response at displacement u (n_dofs,) (or an unknown vector, whose u part it takes)."""
        n_gp = self.mesh.n_gauss_points
        F = self.assembler.deformation_gradient(u[: self.unknowns.n_u].reshape(-1, 2))
        J = det2(F)
        if not np.all(np.isfinite(J)) or np.any(J <= 0):
            raise AttemptFailed(f"{int(np.sum(~(J > 0)))} Gauss point(s) inverted (det F <= 0)")
        self.evaluations += 1
        try:
            P, A = self.problem.material.evaluate(F, tangent)
        except MaterialFailure as error:
            raise AttemptFailed(f"material evaluation failed: {error}") from error
        P = np.asarray(P, dtype=float)
        if P.shape != (n_gp, 2, 2):
            raise MaterialError(f"material returned P of shape {P.shape}, expected {(n_gp, 2, 2)}")
        if tangent:
            if A is None:
                raise MaterialError("material returned no tangent although tangent=True was asked")
            A = np.asarray(A, dtype=float)
            if A.shape != (n_gp, 2, 2, 2, 2):
                raise MaterialError(f"material returned A of shape {A.shape}, expected {(n_gp, 2, 2, 2, 2)}")
        if not np.all(np.isfinite(P)) or (tangent and not np.all(np.isfinite(A))):
            raise AttemptFailed("material returned NaN or inf")
        return Evaluation(F, P, A if tangent else None, self._stress_noise(n_gp))

    def _stress_noise(self, n_gp: int) -> ndarray | None:
        """The material's noise of its last P (n_gp, 2, 2), if it measures one (an optional method)."""
        measure = getattr(self.problem.material, "stress_noise", None)
        noise = measure() if callable(measure) else None
        if noise is None:
            return None
        noise = np.asarray(noise, dtype=float)
        if noise.shape != (n_gp, 2, 2) or not np.all(np.isfinite(noise)):
            raise MaterialError(
                f"material returned a stress noise of shape {noise.shape}, expected finite {(n_gp, 2, 2)}"
            )
        return np.abs(noise)

    def external_force(self, u: ndarray, lam: float) -> ndarray:
        """External nodal forces (n_dofs,) at displacement u (n_dofs,) and load factor lam; over the unknowns
        (zero on v) when u is an unknown vector."""
        x = self.mesh.nodes + u[: self.unknowns.n_u].reshape(-1, 2)
        f_ext = np.zeros(self.assembler.n_dofs)
        for edges, pressure in self.bc.pressures:
            f_ext += pressure_force(self.mesh, edges, x, pressure.value(lam))
        for edges, traction in self.bc.tractions:
            f_ext += traction_force(self.mesh, edges, x, traction.value(lam), traction.follower)
        if self.problem.body_force is not None:
            b = np.asarray(self.problem.body_force(self.X_gauss, lam), dtype=float)
            if b.shape != (self.mesh.n_gauss_points, 2):
                raise SettingsError(f"body_force returned shape {b.shape}, expected {(self.mesh.n_gauss_points, 2)}")
            f_ext += self.assembler.body_force(b)
        if self.problem.nodal_forces is not None:
            f_ext += self.problem.nodal_force_vector(lam)
        return self.unknowns.extend(f_ext) if len(u) == self.unknowns.n else f_ext

    def load_stiffness(self, lam: float) -> sp.csr_matrix | None:
        """d f_ext / d u (n_dofs, n_dofs) of the follower loads (pressures, follower tractions), None without any."""
        K_load = None
        for edges, pressure in self.bc.pressures:
            K = pressure_stiffness(self.mesh, edges, pressure.value(lam))
            K_load = K if K_load is None else K_load + K
        for edges, traction in self.bc.tractions:
            if traction.follower:
                K = traction_stiffness(self.mesh, edges, traction.value(lam))
                K_load = K if K_load is None else K_load + K
        return K_load

    def constraints_hold(self, u: ndarray, violation: ndarray, lam: float) -> bool:
        """|C u - d| <= CONSTRAINT_TOLERANCE x the largest of |C u|, |d| and |u| (a pinned DOF has d = 0
        and C u at round-off)."""
        if not len(violation):
            return True
        layout = self.unknowns
        scale = max(np.linalg.norm(layout.C @ u), np.linalg.norm(layout.constraint_rhs(lam)), np.linalg.norm(u), 1e-300)
        return bool(np.linalg.norm(violation) <= CONSTRAINT_TOLERANCE * scale)

    def residual(
        self, u: ndarray, mu: ndarray, lam: float, tangent: bool, stabilisation: Stabilisation | None = None
    ) -> Iterate:
        """The iterate at the unknowns u (n_unknowns,: the displacement, then v) and multipliers mu:
        r = (f_int - f_ext)[free] + C_f^T mu (+ the stabilising force, fem.stabilisation), its relative
        residual and constraint check; with ``tangent`` the material's tangent too."""
        bc = self.unknowns
        evaluation = self.evaluate(u, tangent)
        f_int = self.internal_force(evaluation.P, u)
        f_ext = self.external_force(u, lam)
        R_free = (f_int - f_ext)[bc.free]
        if stabilisation is not None:
            R_free = R_free + stabilisation.force(u[bc.free])
        r = R_free + (self.C_free.T @ mu if len(mu) else 0.0)
        violation = bc.C @ u - bc.constraint_rhs(lam)
        floor = 0.0
        if evaluation.noise is not None:
            # The residual the material's noise alone makes, through the same assembly and scale.
            spread = self.assembler.force_noise(evaluation.noise)[self.bc.free]
            floor = self.relative_residual(spread, f_int, f_ext)
        return Iterate(
            x=u[bc.free],
            multipliers=mu,
            r=r,
            residual=self.relative_residual(r, f_int, f_ext),
            constraints_ok=self.constraints_hold(u, violation, lam) and bc.auxiliary_hold(r, R_free, u),
            has_tangent=evaluation.A is not None,
            data=Linearisation(u, lam, evaluation, f_int, R_free, violation, stabilisation),
            floor=floor,
        )

    def internal_force(self, P: ndarray, u: ndarray) -> ndarray:
        """f_int (n_unknowns,) of the stress P (n_gp, 2, 2) at the unknowns u: the nodal forces, then (with a
        field) the double stress's forces on v."""
        f_int = self.assembler.internal_force(P)
        if self.field is None:
            return f_int
        f_int = self.unknowns.extend(f_int, self.field.force(self.unknowns.split(u)[1]))
        K_link = self.field.penalty_stiffness(self.unknowns.n_u)
        return f_int if K_link is None else f_int + K_link @ u

    def tangent(self, iterate: Iterate) -> sp.csr_matrix:
        """K - K_load (+ the stabilisation's springs) (n_unknowns, n_unknowns) at an iterate, with the
        double stress's block on v; evaluates the material's tangent there if it lacks it."""
        lin: Linearisation = iterate.data
        if lin.evaluation.A is None:
            lin.evaluation = self.evaluate(lin.u, tangent=True)
            iterate.has_tangent = True
        K = self.assembler.stiffness(lin.evaluation.A)
        K_load = self.load_stiffness(lin.lam)
        if K_load is not None:
            K = K - K_load
        if self.field is not None:
            K = self.unknowns.extend_matrix(K, self.field.stiffness())
            K_link = self.field.penalty_stiffness(self.unknowns.n_u)
            K = K if K_link is None else (K + K_link).tocsr()
        if lin.stabilisation is not None:
            K = lin.stabilisation.stiffen(K, self.unknowns.free)
        return K

    def correction(self, K: sp.csr_matrix, iterate: Iterate) -> tuple[ndarray, ndarray]:
        """Newton's correction of the free DOFs (n_free,) and the new total multipliers at an iterate."""
        lin: Linearisation = iterate.data
        return self.solve_linear(K, lin.R_free, lin.violation)

    def predict(
        self,
        u: ndarray,
        mu: ndarray,
        lam: float,
        jump: ndarray,
        trust_radius: float | None = None,
        refresh_below: float = 0.0,
        stabilisation: float | None = None,
    ) -> Prediction:
        """The tangent predictor: the converged state u (n_dofs,) moved by the linearised response to the
        prescribed increment ``jump`` (n_fixed,) of the Dirichlet DOFs, from the predictor's iterate (the
        converged state at lam); with a ``stabilisation`` factor, the springs made from the operator there,
        which the response includes. With ``trust_radius`` the response of the free DOFs is shortened so
        that no entry of F - F(u) exceeds it where the jump alone does not; a held tangent whose response is
        shortened below ``refresh_below`` is dropped and the predictor computed again
        (NewtonSettings.refresh_below)."""
        bc = self.unknowns
        moved = u.copy()
        moved[bc.fixed] += jump
        response = (u, moved, mu, lam, jump, trust_radius, stabilisation)
        prediction = self._linear_response(*response)
        if prediction.step_length < refresh_below and forget_tangent(self.problem.material):
            # A tangent the material held from earlier steps predicts a response beyond the trust region:
            # measured past the peak of the lubricated test, such a held secant tangent (not elliptic)
            # split the 16 equal Gauss points apart and the attempt stalled; the material's fresh one did not.
            logger.info(
                "lam=%.6g: the held tangent's predictor left the trust region (step length %.3g): predicting "
                "again with the material's fresh tangent", lam, prediction.step_length,
            )  # fmt: skip
            prediction = self._linear_response(*response)
        return prediction

    def _linear_response(
        self, committed: ndarray, moved: ndarray, mu: ndarray, lam: float, jump: ndarray, trust_radius, stabilisation
    ) -> Prediction:
        """The prediction from the ``committed`` displacement (n_dofs,) along the linearised response of the
        free DOFs and multipliers to the ``jump`` (n_fixed,), its step length 1 without a ``trust_radius``
        (the limit measured from ``committed`` to ``moved``, which has the jump), with the springs of a
        ``stabilisation`` factor (in the response) or None."""
        bc = self.unknowns
        iterate = self.residual(committed, mu, lam, tangent=True)
        lin: Linearisation = iterate.data
        K = self.tangent(iterate)
        springs = None
        if stabilisation is not None:
            springs = Stabilisation.of(stabilisation, K, bc.free, committed)
            K = springs.stiffen(K, bc.free)
        R_free = lin.R_free + K[bc.free][:, bc.fixed] @ jump
        du, mu_new = self.solve_linear(K, R_free, lin.violation + self.C_fixed @ jump)
        step_length = 1.0  # the predictor is a full step (same arithmetic as a Newton update)
        if trust_radius is not None:
            step_length = self._limit(moved, du, trust_radius, origin=committed)
        u = moved.copy()
        u[bc.free] += step_length * du
        return Prediction(u, mu + step_length * (mu_new - mu), iterate, K, du, step_length, springs)

    def system(
        self,
        template: ndarray,
        lam: float,
        trust_radius: float | None = None,
        stabilisation: Stabilisation | None = None,
    ) -> NewtonSystem:
        """Newton's callables at load factor lam; ``template`` (n_dofs,) holds the Dirichlet values. With
        ``trust_radius``, corrections are limited so that none changes an entry of F at any Gauss point by
        more than it (``step_limit``); with ``stabilisation``, its force and springs are in every iterate."""
        free = self.unknowns.free

        def displacement(x: ndarray) -> ndarray:
            u = template.copy()
            u[free] = x
            return u

        def residual(x: ndarray, mu: ndarray, tangent: bool) -> Iterate:
            return self.residual(displacement(x), mu, lam, tangent, stabilisation)

        step_limit = None
        if trust_radius is not None:

            def step_limit(x: ndarray, dx: ndarray) -> float:
                # Around the iterate, not the committed state: a bound on F - F_committed pinned every
                # correction at zero once the predictor had put one point on it (measured on the rough case).
                return self._limit(displacement(x), dx, trust_radius)

        return NewtonSystem(residual=residual, tangent=self.tangent, correction=self.correction, step_limit=step_limit)

    def _limit(self, u: ndarray, du_free: ndarray, radius: float, origin: ndarray | None = None) -> float:
        """largest_step of the correction du_free (n_free,) from u (n_dofs,), F measured from ``origin``'s
        (None: from u's own, a bound on the correction alone)."""
        n_u = self.unknowns.n_u

        def gradient(z: ndarray) -> ndarray:
            return self.assembler.deformation_gradient(z[:n_u].reshape(-1, 2))

        du = np.zeros(self.unknowns.n)
        du[self.unknowns.free] = du_free
        slope = gradient(du) - np.eye(2)
        offset = np.zeros_like(slope) if origin is None else gradient(u) - gradient(origin)
        return largest_step(offset, slope, radius)

    def solve_linear(self, K: sp.csr_matrix, residual_free: ndarray, violation: ndarray) -> tuple[ndarray, ndarray]:
        """Solve [K_ff C_f^T; C_f 0] [du_f; mu] = -[R_f; c]; returns du_f and the total multipliers mu."""
        free = self.unknowns.free
        K_ff = K[free][:, free]
        n_c = self.C_free.shape[0]
        if n_c:
            system = sp.bmat([[K_ff, self.C_free.T], [self.C_free, None]], format="csc")
            rhs = -np.concatenate([residual_free, violation])
        else:
            system, rhs = K_ff.tocsc(), -residual_free
        try:
            factor = spla.splu(system.tocsc(), diag_pivot_thresh=LU_PIVOT_THRESHOLD, **self._ordering)
        except RuntimeError as error:  # SuperLU: "Factor is exactly singular"
            raise AttemptFailed(f"singular tangent: {error}") from None
        solution = np.atleast_1d(factor.solve(rhs))
        if not np.all(np.isfinite(solution)):
            raise AttemptFailed("singular tangent (linear solve gave NaN/inf)")
        return solution[: len(free)], solution[len(free) :]

    def boundary_forces(self, f_int: ndarray, mu: ndarray | None = None) -> dict[str, ndarray]:
        """name -> (2,) sum of the internal nodal forces f_int (n_dofs,; or over the unknowns) over each node set;
        with a micro-gradient, the link's forces on u of the multipliers mu (n_constraints,) too (the link
        is part of the internal virtual work)."""
        forces = f_int[: self.unknowns.n_u]
        if mu is not None and self.field is not None:
            forces = forces + self.unknowns.link_force(mu)
        nodal = forces.reshape(-1, 2)
        return {name: nodal[nodes].sum(axis=0) for name, nodes in self.mesh.node_sets.items()}

    def mean_cauchy(self, F: ndarray, P: ndarray) -> ndarray:
        """(2, 2) current-volume average of the Cauchy stress from F, P (n_gp, 2, 2)."""
        w = self.assembler.weights.reshape(-1)
        return np.einsum("g,giJ,gjJ->ij", w, P, F) / np.dot(w, det2(F))

    def initial_imbalance(self, stress: ndarray) -> float:
        """Relative residual of the uniform reference stress (2, 2) at u = 0, lam = 0, constraint forces removed
        (those of the conditions: a uniform state is the plain element's, v = 0 = Grad u and no link force)."""
        n_gp = self.mesh.n_gauss_points
        f_int = self.assembler.internal_force(np.broadcast_to(stress, (n_gp, 2, 2)))
        f_ext = self.external_force(np.zeros(self.assembler.n_dofs), 0.0)
        r = (f_int - f_ext)[self.bc.free]
        C_free = self.bc.C[:, self.bc.free].tocsr()
        if C_free.shape[0]:
            normal = (C_free @ C_free.T).tocsc()
            mu = np.atleast_1d(spla.spsolve(normal, -(C_free @ r)))
            r = r + C_free.T @ mu
        return self.relative_residual(r, f_int, f_ext)
