"""Quasi-static total-Lagrangian Newton-Raphson with load stepping, step cutting and restart.

One material evaluation per Newton iterate (tangent included); reporting reuses the converged
evaluation, so a step costs exactly (iterations + 1) evaluations, plus line-search trials when asked.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy import ndarray

from .assembly import Assembler, cauchy_from, det2, pressure_load
from .boundary import CompiledConditions, Condition, compile_conditions
from .errors import ConvergenceError, EquilibriumError, MaterialError, MaterialFailure, SettingsError
from .mesh import Mesh, gauss_points
from .protocol import Material

logger = logging.getLogger(__name__)

__all__ = [
    "ConvergenceError",
    "NewtonSettings",
    "Problem",
    "SolveResult",
    "SolverState",
    "StepFields",
    "StepRecord",
    "Stepping",
    "solve",
]

CRITERIA = ("both", "residual", "energy", "either")
PREDICTORS = ("dirichlet", "extrapolate", "tangent")
# Constraint equations are linear: after one Newton correction they hold to round-off.
CONSTRAINT_TOLERANCE = 1e-10
LU_PIVOT_THRESHOLD = 0.1


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise SettingsError(message)


@dataclass(frozen=True)
class Problem:
    """A boundary value problem.

    Attributes:
        conditions: Dirichlet / Pressure / Tie / LinearConstraint instances.
        initial_stress: (2, 2) uniform first Piola-Kirchhoff stress of the reference state; when given,
            solve checks that it is balanced by the loads at lam = 0 (no material evaluation) and reports it.
        body_force: optional b(X, lam): X (n_gp, 2) Gauss points -> (n_gp, 2) dead load per reference area.
        equilibrium_tolerance: largest accepted |imbalance| / |f_int| of the prestressed reference state.
    """

    mesh: Mesh
    material: Material
    conditions: tuple[Condition, ...]
    initial_stress: ndarray | None = None
    body_force: Callable[[ndarray, float], ndarray] | None = None
    equilibrium_tolerance: float = 1e-8

    def __post_init__(self):
        _check(isinstance(self.mesh, Mesh), f"mesh must be a fem.mesh.Mesh, got {type(self.mesh).__name__}")
        for name in ("evaluate", "commit", "revert"):
            _check(callable(getattr(self.material, name, None)), f"material lacks the protocol method {name}()")
        object.__setattr__(self, "conditions", tuple(self.conditions))
        if self.initial_stress is not None:
            stress = np.asarray(self.initial_stress, dtype=float)
            _check(stress.shape == (2, 2), f"initial_stress must have shape (2, 2), got {stress.shape}")
            object.__setattr__(self, "initial_stress", stress)


@dataclass(frozen=True)
class NewtonSettings:
    """Newton-Raphson settings.

    Convergence (``criterion``): "both" needs relative residual <= residual_tolerance and relative energy
    <= energy_tolerance; "residual", "energy", or "either" of them. The relative residual is
    |r_free| / max(|f_int|, |f_ext|); the relative energy is |du . r| / |du_0 . r_0| (first iterate of the
    step), so it is not tested at the first iterate: a predictor that already balances is converged.
    A step fails (and is cut) after max_iterations corrections, when the residual grows beyond
    divergence_factor times its first value, or on a failed material evaluation (NaN/inf, MaterialFailure,
    inverted Gauss point).
    predictor: "dirichlet" (previous u, prescribed increment on Dirichlet DOFs only), "extrapolate"
    (previous u plus the last step's increment scaled to this one, then the Dirichlet values), or
    "tangent" (the first iterate is the converged state itself; its tangent carries the prescribed
    increment into the interior through the linear solve, so a homogeneous problem stays homogeneous
    from the first iterate: what lets identical DEM Gauss points share their runs).
    tangent_on_demand: evaluate the stress alone first and ask for the tangent only when the iterate
    is not converged (for materials whose tangent costs extra work, such as the DEM perturbation
    tangent; a material that caches the stress of a repeated F pays nothing for the second call).
    line_search: backtracking on du . r(u + s du) with evaluate(tangent=False), accepted when
    |g(s)| <= line_search_tolerance |g(0)|, at most line_search_max trials.
    acceptable_residual: for materials whose stress is noisy on the scale of Newton's last corrections
    (a DEM REV): when an attempt fails (max_iterations, divergence, a failed evaluation) or its residual
    has made no real progress (below STALL_PROGRESS = 0.9 times the last progress) for stall_iterations
    iterates, the best iterate of the attempt is accepted if its relative residual is <= acceptable_residual
    (and its constraints hold); it is evaluated again (a material that caches repeated trials pays nothing)
    and the step is converged "at the noise floor" (StepRecord.noise_floor). None (default) never accepts
    such an iterate.
    """

    residual_tolerance: float = 1e-8
    energy_tolerance: float = 1e-16
    max_iterations: int = 20
    line_search: bool = False
    line_search_tolerance: float = 0.5
    line_search_max: int = 6
    divergence_factor: float = 1e4
    criterion: str = "both"
    predictor: str = "dirichlet"
    tangent_on_demand: bool = False
    acceptable_residual: float | None = None
    stall_iterations: int = 3

    def __post_init__(self):
        for name in ("residual_tolerance", "energy_tolerance", "divergence_factor", "line_search_tolerance"):
            value = getattr(self, name)
            _check(np.isfinite(value) and value > 0, f"{name} must be finite and > 0, got {value!r}")
        _check(
            isinstance(self.max_iterations, int) and self.max_iterations >= 1,
            f"max_iterations must be an integer >= 1, got {self.max_iterations!r}",
        )
        _check(self.line_search_max >= 1, f"line_search_max must be >= 1, got {self.line_search_max!r}")
        if self.acceptable_residual is not None:
            _check(
                np.isfinite(self.acceptable_residual) and self.acceptable_residual >= self.residual_tolerance,
                f"acceptable_residual must be None or finite and >= residual_tolerance "
                f"({self.residual_tolerance!r}), got {self.acceptable_residual!r}",
            )
        _check(
            isinstance(self.stall_iterations, int) and self.stall_iterations >= 1,
            f"stall_iterations must be an integer >= 1, got {self.stall_iterations!r}",
        )
        _check(self.criterion in CRITERIA, f"criterion must be one of {CRITERIA}, got {self.criterion!r}")
        _check(self.predictor in PREDICTORS, f"predictor must be one of {PREDICTORS}, got {self.predictor!r}")


@dataclass(frozen=True)
class Stepping:
    """Load stepping.

    The solve visits the milestones load_factors (default: i / n_steps, i = 1..n_steps) in order and
    never steps across one. A failed step is retried with increment * cut_factor down to min_increment;
    after a step with at most easy_iterations corrections the increment grows by grow_factor up to
    max_increment (default: the largest milestone spacing).
    """

    n_steps: int = 10
    load_factors: tuple[float, ...] | None = None
    min_increment: float = 1e-4
    max_increment: float | None = None
    cut_factor: float = 0.5
    grow_factor: float = 1.5
    easy_iterations: int = 4

    def __post_init__(self):
        _check(
            isinstance(self.n_steps, int) and self.n_steps >= 1,
            f"n_steps must be an integer >= 1, got {self.n_steps!r}",
        )
        if self.load_factors is not None:
            factors = tuple(float(v) for v in self.load_factors)
            _check(len(factors) >= 1 and all(np.isfinite(factors)), f"load_factors must be finite, got {factors}")
            _check(
                all(a != b for a, b in pairwise(factors)),
                f"consecutive load_factors must differ, got {factors}",
            )
            object.__setattr__(self, "load_factors", factors)
        _check(0 < self.min_increment, f"min_increment must be > 0, got {self.min_increment!r}")
        if self.max_increment is not None:
            _check(
                self.max_increment >= self.min_increment,
                f"max_increment must be >= min_increment = {self.min_increment}, got {self.max_increment!r}",
            )
        _check(0 < self.cut_factor < 1, f"cut_factor must lie in (0, 1), got {self.cut_factor!r}")
        _check(self.grow_factor >= 1, f"grow_factor must be >= 1, got {self.grow_factor!r}")
        _check(self.easy_iterations >= 0, f"easy_iterations must be >= 0, got {self.easy_iterations!r}")

    @property
    def milestones(self) -> tuple[float, ...]:
        if self.load_factors is not None:
            return self.load_factors
        return tuple(i / self.n_steps for i in range(1, self.n_steps + 1))

    @property
    def largest_increment(self) -> float:
        if self.max_increment is not None:
            return float(self.max_increment)
        points = (0.0, *self.milestones)
        spacing = max(abs(b - a) for a, b in pairwise(points))
        return max(spacing, self.min_increment)


@dataclass
class SolverState:
    """Everything needed to continue a solve exactly (the material's own state is the caller's).

    Attributes:
        displacement: (n_nodes, 2) converged nodal displacements.
        load_factor: lam of that state; step: converged steps so far; increment: |dlam| of the next try.
        milestone: index of the next milestone of the Stepping.
        multipliers: (n_constraints,) Lagrange multipliers of ties and linear constraints.
        previous_displacement: (n_nodes, 2) the converged state before (for the extrapolating predictor).
        previous_increment: dlam of the last converged step (0 before the first).
    """

    displacement: ndarray
    load_factor: float = 0.0
    step: int = 0
    increment: float = 0.0
    milestone: int = 0
    multipliers: ndarray = field(default_factory=lambda: np.zeros(0))
    previous_displacement: ndarray | None = None
    previous_increment: float = 0.0

    def to_arrays(self) -> dict[str, ndarray]:
        """Plain arrays (for HDF5 checkpoints); ``from_arrays`` inverts it exactly."""
        previous = self.displacement if self.previous_displacement is None else self.previous_displacement
        return {
            "displacement": np.array(self.displacement, dtype=float),
            "load_factor": np.array(self.load_factor, dtype=float),
            "step": np.array(self.step, dtype=np.int64),
            "increment": np.array(self.increment, dtype=float),
            "milestone": np.array(self.milestone, dtype=np.int64),
            "multipliers": np.array(self.multipliers, dtype=float),
            "previous_displacement": np.array(previous, dtype=float),
            "previous_increment": np.array(self.previous_increment, dtype=float),
        }

    @classmethod
    def from_arrays(cls, arrays: dict) -> SolverState:
        missing = {"displacement", "load_factor", "step", "increment", "milestone"} - set(arrays)
        if missing:
            raise SettingsError(f"SolverState arrays lack {sorted(missing)}")
        return cls(
            displacement=np.array(arrays["displacement"], dtype=float),
            load_factor=float(arrays["load_factor"][()]),
            step=int(arrays["step"][()]),
            increment=float(arrays["increment"][()]),
            milestone=int(arrays["milestone"][()]),
            multipliers=np.array(arrays.get("multipliers", np.zeros(0)), dtype=float),
            previous_displacement=np.array(arrays["previous_displacement"], dtype=float)
            if "previous_displacement" in arrays
            else None,
            previous_increment=float(np.asarray(arrays.get("previous_increment", 0.0))[()]),
        )


@dataclass
class StepRecord:
    """History of one converged step.

    residuals, energies: per Newton iterate (relative residual, relative energy; energies[0] = 1).
    boundary_forces: name -> (2,) sum of internal nodal forces over the named node set (the reaction of
        the supports plus the external load applied on those nodes).
    mean_cauchy: (2, 2) volume average of the Cauchy stress over the current configuration.
    evaluations: material evaluations of this step (all attempts); cuts: failed attempts before success.
    noise_floor: the step was accepted at its best iterate (NewtonSettings.acceptable_residual).
    """

    step: int
    load_factor: float
    iterations: int
    residuals: list[float]
    energies: list[float]
    boundary_forces: dict[str, ndarray]
    mean_cauchy: ndarray
    wall_time: float
    cuts: int
    evaluations: int
    increment: float
    noise_floor: bool = False


@dataclass
class StepFields:
    """Fields of one converged step: F, P, cauchy (n_gp, 2, 2) at the Gauss points, u (n_nodes, 2),
    and the SolverState to checkpoint (restart with ``solve(..., start=fields.state)``)."""

    step: int
    load_factor: float
    F: ndarray
    P: ndarray
    cauchy: ndarray
    displacement: ndarray
    state: SolverState | None = None


@dataclass
class SolveResult:
    """history: StepRecord per converged step; state: the final SolverState; fields: StepFields per
    converged step (empty when keep_fields=False); initial_imbalance: relative imbalance of the
    prestressed reference state (None without Problem.initial_stress)."""

    history: list[StepRecord]
    state: SolverState
    fields: list[StepFields]
    initial_imbalance: float | None = None


class _StepFailed(Exception):
    """A Newton attempt failed; the caller reverts and cuts."""


@dataclass
class _Evaluation:
    F: ndarray
    P: ndarray
    A: ndarray | None


class _Discretisation:
    """The problem on DOFs: residual, tangent and constrained linear solves (no stepping logic)."""

    def __init__(self, problem: Problem):
        self.problem = problem
        self.mesh = problem.mesh
        self.assembler = Assembler(problem.mesh)
        self.bc: CompiledConditions = compile_conditions(problem.mesh, problem.conditions)
        self.C_free = self.bc.C[:, self.bc.free].tocsr()
        self.C_fixed = self.bc.C[:, self.bc.fixed].tocsr()
        self.X_gauss = gauss_points(problem.mesh) if problem.body_force is not None else None
        self.evaluations = 0

    def evaluate(self, u: ndarray, tangent: bool) -> _Evaluation:
        """Material response at displacement u (n_dofs,); raises _StepFailed on a failed evaluation."""
        n_gp = self.mesh.n_gauss_points
        F = self.assembler.deformation_gradient(u.reshape(-1, 2))
        J = det2(F)
        if not np.all(np.isfinite(J)) or np.any(J <= 0):
            raise _StepFailed(f"{int(np.sum(~(J > 0)))} Gauss point(s) inverted (det F <= 0)")
        self.evaluations += 1
        try:
            P, A = self.problem.material.evaluate(F, tangent)
        except MaterialFailure as error:
            raise _StepFailed(f"material evaluation failed: {error}") from error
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
            raise _StepFailed("material returned NaN or inf")
        return _Evaluation(F, P, A if tangent else None)

    def external(self, u: ndarray, lam: float, tangent: bool) -> tuple[ndarray, sp.csr_matrix | None]:
        """External forces (n_dofs,) and their load stiffness d f_ext / d u (follower pressures)."""
        x = self.mesh.nodes + u.reshape(-1, 2)
        f_ext = np.zeros(self.assembler.n_dofs)
        K_load = None
        for edges, pressure in self.bc.pressures:
            f, K = pressure_load(self.mesh, edges, x, pressure.value(lam))
            f_ext += f
            if tangent:
                K_load = K if K_load is None else K_load + K
        if self.problem.body_force is not None:
            b = np.asarray(self.problem.body_force(self.X_gauss, lam), dtype=float)
            if b.shape != (self.mesh.n_gauss_points, 2):
                raise SettingsError(f"body_force returned shape {b.shape}, expected {(self.mesh.n_gauss_points, 2)}")
            f_ext += self.assembler.body_force(b)
        return f_ext, K_load

    def constraint_violation(self, u: ndarray, lam: float) -> ndarray:
        return self.bc.C @ u - self.bc.constraint_rhs(lam)

    def solve_linear(self, K: sp.csr_matrix, residual_free: ndarray, violation: ndarray) -> tuple[ndarray, ndarray]:
        """Solve [K_ff C_f^T; C_f 0] [du_f; mu] = -[R_f; c]; returns du_f and the total multipliers mu."""
        free = self.bc.free
        K_ff = K[free][:, free]
        n_c = self.C_free.shape[0]
        if n_c:
            system = sp.bmat([[K_ff, self.C_free.T], [self.C_free, None]], format="csc")
            rhs = -np.concatenate([residual_free, violation])
        else:
            system, rhs = K_ff.tocsc(), -residual_free
        try:
            # The pattern is structurally symmetric (even when the DEM tangent is not): minimum degree on
            # A^T + A with preference for diagonal pivots is 3-6x faster than SuperLU's default here;
            # the threshold still lets it pivot off the zero diagonal of the multiplier block.
            factor = spla.splu(
                system.tocsc(),
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=LU_PIVOT_THRESHOLD,
                options={"SymmetricMode": True},
            )
        except RuntimeError as error:  # SuperLU: "Factor is exactly singular"
            raise _StepFailed(f"singular tangent: {error}") from None
        solution = np.atleast_1d(factor.solve(rhs))
        if not np.all(np.isfinite(solution)):
            raise _StepFailed("singular tangent (linear solve gave NaN/inf)")
        return solution[: len(free)], solution[len(free) :]

    def boundary_forces(self, f_int: ndarray) -> dict[str, ndarray]:
        nodal = f_int.reshape(-1, 2)
        return {name: nodal[nodes].sum(axis=0) for name, nodes in self.mesh.node_sets.items()}

    def mean_cauchy(self, F: ndarray, P: ndarray) -> ndarray:
        w = self.assembler.weights.reshape(-1)
        return np.einsum("g,giJ,gjJ->ij", w, P, F) / np.dot(w, det2(F))

    def initial_imbalance(self, stress: ndarray) -> float:
        """|R_free| / |f_int| of the uniform reference stress at u = 0, lam = 0, constraint forces removed."""
        n_gp = self.mesh.n_gauss_points
        f_int = self.assembler.internal_force(np.broadcast_to(stress, (n_gp, 2, 2)))
        u = np.zeros(self.assembler.n_dofs)
        f_ext, _ = self.external(u, 0.0, tangent=False)
        r = (f_int - f_ext)[self.bc.free]
        if self.C_free.shape[0]:
            normal = (self.C_free @ self.C_free.T).tocsc()
            mu = np.atleast_1d(spla.spsolve(normal, -(self.C_free @ r)))
            r = r + self.C_free.T @ mu
        scale = max(np.linalg.norm(f_int), np.linalg.norm(f_ext))
        return float(np.linalg.norm(r) / scale) if scale > 0 else 0.0


def _converged(settings: NewtonSettings, k: int, residual: float, energy: float, constraints_ok: bool) -> bool:
    """The convergence test: pure function of the settings and the iterate's norms (see NewtonSettings)."""
    if not constraints_ok:
        return False
    residual_ok = residual <= settings.residual_tolerance
    if k == 0:
        return residual_ok and settings.criterion != "energy"
    energy_ok = energy <= settings.energy_tolerance
    return {
        "both": residual_ok and energy_ok,
        "residual": residual_ok,
        "energy": energy_ok,
        "either": residual_ok or energy_ok,
    }[settings.criterion]


@dataclass
class _Converged:
    u: ndarray
    multipliers: ndarray
    evaluation: _Evaluation
    f_int: ndarray
    iterations: int
    residuals: list[float]
    energies: list[float]
    noise_floor: bool = False


#: A residual is progress when below this fraction of the last progress (acceptable_residual's stall test).
STALL_PROGRESS = 0.9


@dataclass
class _Best:
    """The attempt's iterate of lowest residual (whose constraints hold), for acceptable_residual."""

    residual: float
    iterate: int
    u: ndarray
    multipliers: ndarray
    residuals: list[float]
    energies: list[float]


@dataclass
class _Tracker:
    """An attempt's best iterate and its last real progress (a residual below STALL_PROGRESS x the last)."""

    best: _Best | None = None
    progress_residual: float = np.inf
    progress_iterate: int = 0

    def note(self, k: int, residual: float, u: ndarray, mu: ndarray, residuals: list, energies: list) -> None:
        if self.best is None or residual < self.best.residual:
            self.best = _Best(residual, k, u.copy(), mu.copy(), [*residuals, residual], [*energies, np.nan])
        if residual < STALL_PROGRESS * self.progress_residual:
            self.progress_residual, self.progress_iterate = residual, k

    def stalled(self, k: int, settings: NewtonSettings) -> bool:
        return (
            k - self.progress_iterate >= settings.stall_iterations
            and self.best is not None
            and self.best.residual <= settings.acceptable_residual
        )


class _Stalled(Exception):
    """No STALL_PROGRESS progress of the residual for stall_iterations iterates (see NewtonSettings)."""


def _newton(
    disc: _Discretisation, settings: NewtonSettings, state: SolverState, lam: float, increment: float
) -> _Converged:
    """One load step from the converged ``state`` to load factor lam; raises _StepFailed.

    With ``settings.acceptable_residual``, a failed or stalled attempt falls back on its best iterate
    when that one is acceptable (see NewtonSettings).
    """
    if settings.acceptable_residual is None:
        return _newton_iterations(disc, settings, state, lam, increment, None)
    tracker = _Tracker()
    try:
        return _newton_iterations(disc, settings, state, lam, increment, tracker)
    except (_StepFailed, _Stalled) as failure:
        chosen = tracker.best
        if chosen is None or chosen.residual > settings.acceptable_residual:
            raise _StepFailed(str(failure)) from None
        ev = disc.evaluate(chosen.u, tangent=False)
        logger.warning(
            "step to lam=%.6g: accepted iterate %d at the noise floor (residual %.2e <= acceptable_residual "
            "%.2e) after: %s",
            lam, chosen.iterate, chosen.residual, settings.acceptable_residual, failure,
        )  # fmt: skip
        return _Converged(
            chosen.u,
            chosen.multipliers,
            ev,
            disc.assembler.internal_force(ev.P),
            chosen.iterate,
            chosen.residuals,
            chosen.energies,
            noise_floor=True,
        )


def _newton_iterations(
    disc: _Discretisation,
    settings: NewtonSettings,
    state: SolverState,
    lam: float,
    increment: float,
    tracker: _Tracker | None,
) -> _Converged:
    """Newton's iterations of one attempt; notes the best iterate and the progress in ``tracker``."""
    bc = disc.bc
    u = state.displacement.reshape(-1).copy()
    if settings.predictor == "extrapolate" and state.previous_displacement is not None and state.previous_increment:
        u += (increment / state.previous_increment) * (u - state.previous_displacement.reshape(-1))
    # With the tangent predictor the prescribed increment enters through the first linear solve.
    jump = bc.prescribed(lam)[bc.fixed] - u[bc.fixed]
    if settings.predictor != "tangent":
        u[bc.fixed] += jump
        jump = np.zeros_like(jump)
    mu = state.multipliers.copy()
    residuals: list[float] = []
    energies: list[float] = []
    first_energy = 0.0
    first_residual = None
    # The tangent predictor's iterate (the unchanged state) is not a candidate: norms start after it.
    base = 1 if np.any(jump != 0.0) else 0
    for k in range(settings.max_iterations + base + 1):
        predicting = k < base
        ev = disc.evaluate(u, tangent=predicting or not settings.tangent_on_demand)
        f_int = disc.assembler.internal_force(ev.P)
        f_ext, K_load = disc.external(u, lam, tangent=True)
        R = f_int - f_ext
        r = R[bc.free] + (disc.C_free.T @ mu if len(mu) else 0.0)
        scale = max(np.linalg.norm(f_int), np.linalg.norm(f_ext))
        residual = float(np.linalg.norm(r) / scale) if scale > 0 else 0.0
        violation = disc.constraint_violation(u, lam)
        # |u| too: a homogeneous constraint (a pinned DOF, rhs 0) has C u ~ round-off and rhs 0.
        constraint_scale = max(
            np.linalg.norm(bc.C @ u), np.linalg.norm(bc.constraint_rhs(lam)), np.linalg.norm(u), 1e-300
        )
        constraints_ok = np.linalg.norm(violation) <= CONSTRAINT_TOLERANCE * constraint_scale or not len(violation)
        if tracker is not None and not predicting and constraints_ok:
            tracker.note(k, residual, u, mu, residuals, energies)
            if tracker.stalled(k, settings):
                raise _Stalled(
                    f"residual {residual:.3e}: no {1 - STALL_PROGRESS:.0%} progress on "
                    f"{tracker.progress_residual:.3e} (iterate {tracker.progress_iterate}) for "
                    f"{k - tracker.progress_iterate} iterates"
                )
        if ev.A is None:
            # Stress only so far (tangent_on_demand): when the residual alone decides convergence
            # (the first iterate, or the "residual"/"either" criteria) the tangent is never asked for.
            residual_decides = (k == base and settings.criterion != "energy") or settings.criterion in (
                "residual",
                "either",
            )
            if residual_decides and constraints_ok and residual <= settings.residual_tolerance:
                residuals.append(residual)
                energies.append(1.0 if k == base else float("nan"))
                return _Converged(u, mu, ev, f_int, k, residuals, energies)
            ev = disc.evaluate(u, tangent=True)
        K = disc.assembler.stiffness(ev.A)
        if K_load is not None:
            K = K - K_load
        if predicting:
            # Linearised response to the prescribed jump of the Dirichlet DOFs.
            R_free = R[bc.free] + K[bc.free][:, bc.fixed] @ jump
            du, mu_new = disc.solve_linear(K, R_free, violation + disc.C_fixed @ jump)
        else:
            du, mu_new = disc.solve_linear(K, R[bc.free], violation)
        energy_abs = abs(float(du @ r))
        if k == base:
            first_energy = energy_abs
            first_residual = residual
        energy = energy_abs / first_energy if first_energy > 0 else 0.0
        residuals.append(residual)
        energies.append(energy)
        logger.debug("  lam=%.6g iterate %d: residual %.3e energy %.3e", lam, k, residual, energy)
        if not predicting and _converged(settings, k - base, residual, energy, constraints_ok):
            return _Converged(u, mu, ev, f_int, k, residuals, energies)
        if k == settings.max_iterations + base:
            break
        if (
            not predicting
            and residual > settings.residual_tolerance
            and residual > settings.divergence_factor * first_residual
        ):
            raise _StepFailed(
                f"diverged: residual {residual:.3e} > {settings.divergence_factor:g} x {first_residual:.3e}"
            )
        step_length = (
            _line_search(disc, settings, u, mu, du, mu_new, lam, float(du @ r))
            if settings.line_search and not predicting
            else 1.0
        )
        if predicting:
            u[bc.fixed] += jump
        u[bc.free] += step_length * du
        mu = mu + step_length * (mu_new - mu)
    raise _StepFailed(
        f"no convergence in {settings.max_iterations} iterations (residual {residuals[-1]:.3e}, "
        f"energy {energies[-1]:.3e})"
    )


def _line_search(
    disc: _Discretisation,
    settings: NewtonSettings,
    u: ndarray,
    mu: ndarray,
    du: ndarray,
    mu_new: ndarray,
    lam: float,
    g0: float,
) -> float:
    """Step length s along du from g(s) = du . r(u + s du) with stress-only evaluations."""
    bc = disc.bc
    s = 1.0
    for _ in range(settings.line_search_max):
        trial = u.copy()
        trial[bc.free] += s * du
        try:
            ev = disc.evaluate(trial, tangent=False)
        except _StepFailed:
            s *= 0.5
            continue
        f_ext, _ = disc.external(trial, lam, tangent=False)
        mu_s = mu + s * (mu_new - mu)
        r = (disc.assembler.internal_force(ev.P) - f_ext)[bc.free] + (disc.C_free.T @ mu_s if len(mu) else 0.0)
        g = float(du @ r)
        if abs(g) <= settings.line_search_tolerance * abs(g0):
            return s
        ratio = g0 / (g0 - g) if g0 != g else 0.5
        s = s * ratio if 0.1 < ratio < 1.0 else 0.5 * s
    return s


def solve(
    problem: Problem,
    stepping: Stepping | None = None,
    newton: NewtonSettings | None = None,
    *,
    start: SolverState | None = None,
    on_step: Callable[[StepRecord, StepFields], None] | None = None,
    keep_fields: bool = True,
) -> SolveResult:
    """Solve the problem through the milestones of ``stepping``.

    material.commit() is called once per converged step, material.revert() after every failed attempt.
    ``start`` continues from a checkpointed SolverState exactly as if uninterrupted (the material must be
    in its matching committed state); history then holds only the new steps.

    Raises:
        ConvergenceError: a step failed with the smallest increment; carries the last converged state.
        EquilibriumError: the prestressed reference state (Problem.initial_stress) is not balanced.
    """
    stepping = Stepping() if stepping is None else stepping
    newton = NewtonSettings() if newton is None else newton
    disc = _Discretisation(problem)
    mesh = problem.mesh
    n_constraints = disc.bc.C.shape[0]
    milestones = stepping.milestones
    largest = stepping.largest_increment
    imbalance = None
    if start is None:
        state = SolverState(
            displacement=np.zeros((mesh.n_nodes, 2)),
            increment=min(abs(milestones[0]), largest) or largest,
            multipliers=np.zeros(n_constraints),
        )
        if problem.initial_stress is not None:
            imbalance = disc.initial_imbalance(problem.initial_stress)
            logger.info("prestressed reference state: relative imbalance %.3e", imbalance)
            if imbalance > problem.equilibrium_tolerance:
                raise EquilibriumError(
                    f"the initial stress {problem.initial_stress.tolist()} is not balanced by the loads "
                    "at lam = 0: "
                    f"relative imbalance {imbalance:.3e} > equilibrium_tolerance "
                    f"{problem.equilibrium_tolerance:g}"
                )
    else:
        state = _copy_state(start)
        if state.displacement.shape != (mesh.n_nodes, 2):
            raise SettingsError(
                f"start.displacement has shape {state.displacement.shape}, expected {(mesh.n_nodes, 2)}"
            )
        if len(state.multipliers) != n_constraints:
            raise SettingsError(f"start.multipliers has {len(state.multipliers)} entries, expected {n_constraints}")
    history: list[StepRecord] = []
    fields: list[StepFields] = []
    while state.milestone < len(milestones):
        target = milestones[state.milestone]
        remaining = target - state.load_factor
        size = state.increment
        reaches = abs(remaining) <= size * (1 + 1e-9)
        increment = remaining if reaches else np.copysign(size, remaining)
        lam = target if reaches else state.load_factor + increment
        started = time.perf_counter()
        cuts, evaluations_before = 0, disc.evaluations
        while True:
            try:
                converged = _newton(disc, newton, state, lam, increment)
                break
            except _StepFailed as failure:
                problem.material.revert()
                cuts += 1
                size = abs(increment) * stepping.cut_factor
                logger.warning(
                    "step %d to lam=%.6g failed (%s); cutting the increment to %.3e",
                    state.step + 1,
                    lam,
                    failure,
                    size,
                )
                # (relative slack: 0.9 - 0.8 halved twice is 0.0249999..., which is min_increment 0.025)
                if size < stepping.min_increment * (1 - 1e-9) or increment == 0.0:
                    raise ConvergenceError(
                        f"step {state.step + 1} from lam={state.load_factor:.6g} failed with increment "
                        f"{abs(increment):.3e} (next {size:.3e} < min_increment {stepping.min_increment:g}): "
                        f"{failure}",
                        last_state=_copy_state(state),
                        history=history,
                    ) from None
                reaches = abs(remaining) <= size * (1 + 1e-9)
                increment = remaining if reaches else np.copysign(size, remaining)
                lam = target if reaches else state.load_factor + increment
        problem.material.commit()
        ev = converged.evaluation
        next_size = size
        if converged.iterations <= stepping.easy_iterations:
            next_size = min(size * stepping.grow_factor, largest)
        state = SolverState(
            displacement=converged.u.reshape(-1, 2).copy(),
            load_factor=float(lam),
            step=state.step + 1,
            increment=float(next_size),
            milestone=state.milestone + (1 if reaches else 0),
            multipliers=converged.multipliers.copy(),
            previous_displacement=state.displacement.copy(),
            previous_increment=float(increment),
        )
        record = StepRecord(
            step=state.step,
            load_factor=state.load_factor,
            iterations=converged.iterations,
            residuals=converged.residuals,
            energies=converged.energies,
            boundary_forces=disc.boundary_forces(converged.f_int),
            mean_cauchy=disc.mean_cauchy(ev.F, ev.P),
            wall_time=time.perf_counter() - started,
            cuts=cuts,
            evaluations=disc.evaluations - evaluations_before,
            increment=float(increment),
            noise_floor=converged.noise_floor,
        )
        step_fields = StepFields(
            state.step,
            state.load_factor,
            ev.F,
            ev.P,
            cauchy_from(ev.F, ev.P),
            state.displacement,
            _copy_state(state),
        )
        logger.info(
            "step %d lam=%.6g: %d iterations, residual %.2e, energy %.2e, %d cut(s)",
            record.step, record.load_factor, record.iterations,
            record.residuals[-1], record.energies[-1], cuts,
        )  # fmt: skip
        history.append(record)
        if keep_fields:
            fields.append(step_fields)
        if on_step is not None:
            on_step(record, step_fields)
    return SolveResult(history, state, fields, imbalance)


def _copy_state(state: SolverState) -> SolverState:
    return SolverState.from_arrays(state.to_arrays())
