"""Instrumentation of fem's solver from outside: what each Newton iterate asked of each Gauss point.

``Recorder.install()`` wraps (monkeypatches, reversibly) fem.solver's ``_attempt`` (attempt boundaries
and outcome), ``Discretisation.evaluate`` (u, F, P, A of every material call),
``Discretisation.solve_linear`` (the operator K actually factorised), ``Discretisation.load_stiffness``
(optionally dropping the follower load stiffness) and fem.newton's two line searches (trial step
lengths). Nothing in fem/ is edited; tests/bench/test_diagnosis_instrument.py checks that the patched
names still exist and that the split below closes.

Per iterate k -> k+1 of an attempt the recorder splits the new residual exactly as

    r_{k+1} = r_k + [K du]_free + sum_g e_g + e_load,

with du = u_{k+1} - u_k (fixed DOFs included: the predictor's jump), K the operator used,
e_g = [B_g^T w_g (P_g^{k+1} - P_g^k - A_g : dF_g)]_free the linearisation error of Gauss point g
through the assembly, and e_load = -[f_ext(u_{k+1}) - f_ext(u_k) - K_load du]_free that of the
follower pressure. All norms are divided by the scale max(|f_int|, |f_ext|) of iterate k+1 (the
solver's "total" residual norm; the rough case has no constraint rows). A stabilised attempt
(fem.NewtonSettings.stabilisation) is recorded too, but its springs are in K and not in r: its split does
not close.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace

import numpy as np

from fem import newton as fem_newton
from fem import solver as fem_solver
from fem.discretisation import Discretisation
from fem.errors import AttemptFailed

log = logging.getLogger("diagnosis")


class TimeLimit(Exception):
    """The wall-clock budget of a diagnosis run is spent (raised from inside an evaluation)."""


@dataclass
class Iterate:
    """One Newton iterate of an attempt (the state u_k at which the material was evaluated)."""

    u: np.ndarray
    F: np.ndarray
    P: np.ndarray
    A: np.ndarray | None = None
    K: object | None = None
    residual: float = np.nan
    step_length: float = np.nan
    trials: list = field(default_factory=list)  # line search: (s, g/g0 or r/r0, relative residual)


@dataclass
class Attempt:
    """One call of fem.solver._attempt: a step (or a cut step) from a committed state to lam."""

    lam: float
    increment: float
    committed_F: np.ndarray
    iterates: list[Iterate] = field(default_factory=list)
    outcome: str = ""
    wall_time: float = 0.0
    failed_F: np.ndarray | None = None  # F of an evaluation the material refused (|dF| > max_increment)


def per_gauss_point_forces(assembler, P: np.ndarray) -> np.ndarray:
    """Internal nodal forces of each Gauss point alone: (n_gp, n_dofs) from P (n_gp, 2, 2)."""
    n_gp = P.shape[0]
    Pe = P.reshape(*assembler.weights.shape, 2, 2)
    fe = np.einsum("eqiJ,eqaJ,eq->eqai", Pe, assembler.G, assembler.weights).reshape(n_gp, -1)
    dofs = np.repeat(assembler.element_dofs, assembler.weights.shape[1], axis=0)  # (n_gp, 2 n_en)
    out = np.zeros((n_gp, assembler.n_dofs))
    np.add.at(out, (np.arange(n_gp)[:, None], dofs), fe)
    return out


def free_residual(disc, u: np.ndarray, P: np.ndarray, lam: float) -> tuple[np.ndarray, float]:
    """r_free = (f_int - f_ext)[free] (n_free,) and the solver's scale max(|f_int|, |f_ext|)."""
    f_int = disc.assembler.internal_force(P)
    f_ext = disc.external_force(u, lam)
    scale = max(np.linalg.norm(f_int), np.linalg.norm(f_ext))
    return (f_int - f_ext)[disc.bc.free], scale


def linearisation_error(A: np.ndarray, P0: np.ndarray, P1: np.ndarray, dF: np.ndarray) -> np.ndarray:
    """P1 - P0 - A : dF per Gauss point, (n_gp, 2, 2)."""
    return P1 - P0 - np.einsum("giJkL,gkL->giJ", A, dF)


class Recorder:
    """Collects Attempts while installed; ``drop_load_stiffness`` zeroes K_load in the operator."""

    def __init__(self, *, drop_load_stiffness: bool = False, deadline: float | None = None):
        self.attempts: list[Attempt] = []
        self.drop_load_stiffness = drop_load_stiffness
        self.deadline = deadline
        self.disc = None
        self._saved: dict[tuple[object, str], object] = {}
        self._in_line_search = False

    # -- patching ------------------------------------------------------------------------------
    def install(self) -> Recorder:
        self._patch(fem_solver, "_attempt", self._attempt)
        self._patch(fem_newton, "line_search", self._line_search)
        self._patch(fem_newton, "residual_line_search", self._line_search)
        self._patch(Discretisation, "evaluate", self._evaluate)
        self._patch(Discretisation, "solve_linear", self._solve_linear)
        self._patch(Discretisation, "load_stiffness", self._load_stiffness)
        return self

    def uninstall(self) -> None:
        for (owner, name), original in self._saved.items():
            setattr(owner, name, original)
        self._saved.clear()

    def _patch(self, owner, name: str, wrapper) -> None:
        original = getattr(owner, name)
        self._saved[(owner, name)] = original
        setattr(owner, name, wrapper(original))

    def __enter__(self):
        return self.install()

    def __exit__(self, *exc):
        self.uninstall()

    # -- wrappers ------------------------------------------------------------------------------
    def _attempt(self, original):
        def wrapped(disc, settings, state, lam, increment, last, stabilise=False):
            self.disc = disc
            committed = getattr(disc.problem.material, "committed_F", None)
            if committed is None:  # a material without committed_F (a fem material): F of the state
                committed = disc.assembler.deformation_gradient(state.displacement.reshape(-1, 2))
            attempt = Attempt(float(lam), float(increment), committed.copy())
            self.attempts.append(attempt)
            started = time.perf_counter()
            try:
                result = original(disc, settings, state, lam, increment, last, stabilise)
            except AttemptFailed as failure:
                attempt.outcome = f"failed: {failure}"
                raise
            finally:
                attempt.wall_time = time.perf_counter() - started
            attempt.outcome = f"{result.outcome.value} (iterate {result.iterations})"
            return result

        return wrapped

    def _evaluate(self, original):
        recorder = self

        def wrapped(disc, u, tangent):
            if recorder.deadline is not None and time.time() > recorder.deadline:
                raise TimeLimit("diagnosis time budget spent")
            attempt = recorder.attempts[-1] if recorder.attempts else None
            try:
                ev = original(disc, u, tangent)
            except AttemptFailed:
                if attempt is not None and not recorder._in_line_search:
                    attempt.failed_F = disc.assembler.deformation_gradient(u.reshape(-1, 2))
                raise
            if attempt is None or recorder._in_line_search:
                return ev
            last = attempt.iterates[-1] if attempt.iterates else None
            if last is not None and np.array_equal(last.u, u):
                if ev.A is not None:
                    last.A = ev.A
            else:
                residual = recorder.residual(disc, u, ev.P, attempt.lam)
                attempt.iterates.append(Iterate(u.copy(), ev.F, ev.P, ev.A, residual=residual))
            return ev

        return wrapped

    def _solve_linear(self, original):
        recorder = self

        def wrapped(disc, K, residual_free, violation):
            if recorder.attempts and recorder.attempts[-1].iterates:
                recorder.attempts[-1].iterates[-1].K = K
            return original(disc, K, residual_free, violation)

        return wrapped

    def _load_stiffness(self, original):
        recorder = self

        def wrapped(disc, lam):
            return None if recorder.drop_load_stiffness else original(disc, lam)

        return wrapped

    def _line_search(self, original):
        """Either line search of fem.newton: its last argument before ``s`` is g0 (dx . r) for the
        energy rule, the relative residual for the "residual" rule; trials record the ratio to it."""
        recorder = self

        def wrapped(system, settings, x, mu, dx, mu_new, reference, s=1.0):
            trials = []
            energy_rule = settings.line_search_rule != "residual"

            def logging_residual(trial_x, trial_mu, tangent):
                along = float(np.dot(trial_x - x, dx) / np.dot(dx, dx))
                try:
                    trial = system.residual(trial_x, trial_mu, tangent)
                except AttemptFailed:
                    trials.append((along, np.nan, np.nan))  # refused (|dF| > max_increment): halved
                    raise
                measure = float(dx @ trial.r) if energy_rule else trial.residual
                trials.append((along, measure / reference if reference else np.nan, trial.residual))
                return trial

            recorder._in_line_search = True
            try:
                s = original(replace(system, residual=logging_residual), settings, x, mu, dx, mu_new, reference, s)
            finally:
                recorder._in_line_search = False
            it = recorder.attempts[-1].iterates[-1]
            it.step_length, it.trials = float(s), trials
            log.debug("line search: s = %.3g after trials %s", s, [(round(a, 3), round(b, 3)) for a, b, _ in trials])
            return s

        return wrapped

    # -- residual and its split ----------------------------------------------------------------
    def residual(self, disc, u: np.ndarray, P: np.ndarray, lam: float) -> float:
        """The solver's relative residual (the rough case has no constraint rows: r = R_free)."""
        r, scale = free_residual(disc, u, P, lam)
        return float(np.linalg.norm(r) / scale)

    def split(self, attempt: Attempt, k: int) -> dict:
        """Exact split of r_{k+1} (see the module docstring) and the Gauss points' shares of it."""
        disc = self.disc
        a, b = attempt.iterates[k], attempt.iterates[k + 1]
        free = disc.bc.free
        # On the next iterate's scale, as the solver measures its residual.
        r0, _ = free_residual(disc, a.u, a.P, attempt.lam)
        r1, scale = free_residual(disc, b.u, b.P, attempt.lam)
        du = b.u - a.u
        dF = b.F - a.F
        K = a.K
        Kdu = (K @ du)[free] if K is not None else np.zeros_like(r0)
        e_gp = per_gauss_point_forces(disc.assembler, linearisation_error(a.A, a.P, b.P, dF))[:, free]
        load_stiffness = self._saved.get((Discretisation, "load_stiffness"), Discretisation.load_stiffness)
        f0, f1 = disc.external_force(a.u, attempt.lam), disc.external_force(b.u, attempt.lam)
        K_used_load = None if self.drop_load_stiffness else load_stiffness(disc, attempt.lam)
        load_lin = (K_used_load @ du)[free] if K_used_load is not None else 0.0
        e_load = -((f1 - f0)[free] - load_lin)
        check = r0 + Kdu + e_gp.sum(axis=0) + e_load - r1
        return {
            "r0": np.linalg.norm(r0) / scale,
            "r1": np.linalg.norm(r1) / scale,
            "linear_model": np.linalg.norm(r0 + Kdu) / scale,
            "gauss_points": np.linalg.norm(e_gp.sum(axis=0)) / scale,
            "per_gp": np.linalg.norm(e_gp, axis=1) / scale,
            "load": np.linalg.norm(e_load) / scale,
            "closure": np.linalg.norm(check) / scale,
            "r1_vector": r1 / scale,
            "dF_correction": np.abs(dF).reshape(len(dF), -1).max(axis=1),
        }
