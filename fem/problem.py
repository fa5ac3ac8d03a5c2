"""The boundary value problem and the records of a solve: ``Problem``, ``SolverState`` (what a restart
needs), ``StepRecord`` (one converged step's history), ``StepFields`` and ``SolveResult``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy import ndarray

from .boundary import Condition
from .errors import SettingsError, require
from .mesh import Mesh
from .protocol import Material
from .second_gradient import NO_REGULARISATION, Regularisation


@dataclass(frozen=True)
class Problem:
    """A boundary value problem.

    Attributes:
        conditions: Dirichlet / Pressure / Tie / LinearConstraint instances.
        initial_stress: (2, 2) uniform first Piola-Kirchhoff stress of the reference state; when given,
            solve checks that it is balanced by the loads at lam = 0 (no material evaluation) and reports it.
        body_force: optional b(X, lam): X (n_gp, 2) Gauss points -> (n_gp, 2) dead load per reference area.
        nodal_forces: optional external nodal forces (dead loads): an array (n_nodes, 2) scaled by lam, or
            a callable lam -> (n_nodes, 2).
        equilibrium_tolerance: largest accepted |imbalance| / |f_int| of the prestressed reference state.
        regularisation: the plain element ("none", the default) or the second-gradient mixed element
            (fem.second_gradient); the material sees F from u only either way.
    """

    mesh: Mesh
    material: Material
    conditions: tuple[Condition, ...]
    initial_stress: ndarray | None = None
    body_force: Callable[[ndarray, float], ndarray] | None = None
    equilibrium_tolerance: float = 1e-8
    nodal_forces: ndarray | Callable[[float], ndarray] | None = None
    regularisation: Regularisation = NO_REGULARISATION

    def __post_init__(self):
        require(isinstance(self.mesh, Mesh), f"mesh must be a fem.mesh.Mesh, got {type(self.mesh).__name__}")
        require(
            isinstance(self.regularisation, Regularisation),
            f"regularisation must be a fem.second_gradient.Regularisation, got {type(self.regularisation).__name__}",
        )
        for name in ("evaluate", "commit", "revert"):
            require(callable(getattr(self.material, name, None)), f"material lacks the protocol method {name}()")
        object.__setattr__(self, "conditions", tuple(self.conditions))
        if self.initial_stress is not None:
            stress = np.asarray(self.initial_stress, dtype=float)
            require(stress.shape == (2, 2), f"initial_stress must have shape (2, 2), got {stress.shape}")
            object.__setattr__(self, "initial_stress", stress)
        if self.nodal_forces is not None and not callable(self.nodal_forces):
            forces = np.array(self.nodal_forces, dtype=float)
            self._check_nodal_forces(forces, "nodal_forces")
            object.__setattr__(self, "nodal_forces", forces)

    def _check_nodal_forces(self, forces: ndarray, what: str) -> None:
        expected = (self.mesh.n_nodes, 2)
        require(forces.shape == expected, f"{what} must have shape {expected}, got {forces.shape}")
        require(bool(np.all(np.isfinite(forces))), f"{what} must be finite")

    def nodal_force_vector(self, lam: float) -> ndarray:
        """The external nodal forces at lam as a DOF vector (n_dofs,) (dof = 2 * node + component)."""
        if callable(self.nodal_forces):
            forces = np.asarray(self.nodal_forces(lam), dtype=float)
            self._check_nodal_forces(forces, f"nodal_forces(lam={lam})")
            return forces.reshape(-1)
        return (self.nodal_forces * lam).reshape(-1)


@dataclass
class SolverState:
    """Everything needed to continue a solve exactly (the material's own state is the caller's).

    Attributes:
        displacement: (n_nodes, 2) converged nodal displacements.
        load_factor: lam of that state; step: converged steps so far; increment: |dlam| of the next try.
        milestone: index of the next milestone of the Stepping.
        multipliers: (n_constraints,) Lagrange multipliers of ties and linear constraints.
        previous_displacement: (n_nodes, 2) the converged state before (for the extrapolating predictor).
        previous_multipliers: (n_constraints,) its multipliers (the reactions extrapolate with the displacement).
        previous_increment: dlam of the last converged step if it was easy (Stepping.easy_iterations, converged
            to the tolerance), the path the extrapolating predictor follows; 0 before the first and after any
            other.
        extrapolation_leads: whether predictor "nearer" starts the next step from the extrapolation (it came
            nearer the last step's converged state than the tangent predictor, fem.predictor.Starts).
        micro_gradient: (n_v,) the converged micro-gradient unknowns of a second-gradient regularisation
            (empty without one; its multipliers are at the end of ``multipliers``).
    """

    displacement: ndarray
    load_factor: float = 0.0
    step: int = 0
    increment: float = 0.0
    milestone: int = 0
    multipliers: ndarray = field(default_factory=lambda: np.zeros(0))
    previous_displacement: ndarray | None = None
    previous_increment: float = 0.0
    previous_multipliers: ndarray | None = None
    extrapolation_leads: bool = False
    micro_gradient: ndarray = field(default_factory=lambda: np.zeros(0))

    def to_arrays(self) -> dict[str, ndarray]:
        """Plain arrays (for HDF5 checkpoints); ``from_arrays`` inverts it exactly."""
        previous = self.displacement if self.previous_displacement is None else self.previous_displacement
        reactions = self.multipliers if self.previous_multipliers is None else self.previous_multipliers
        # Only a regularised state has the key: a plain one's arrays stay what they were.
        micro = {"micro_gradient": np.array(self.micro_gradient, dtype=float)} if len(self.micro_gradient) else {}
        return {
            "displacement": np.array(self.displacement, dtype=float),
            "load_factor": np.array(self.load_factor, dtype=float),
            "step": np.array(self.step, dtype=np.int64),
            "increment": np.array(self.increment, dtype=float),
            "milestone": np.array(self.milestone, dtype=np.int64),
            "multipliers": np.array(self.multipliers, dtype=float),
            "previous_displacement": np.array(previous, dtype=float),
            "previous_increment": np.array(self.previous_increment, dtype=float),
            "previous_multipliers": np.array(reactions, dtype=float),
            "extrapolation_leads": np.array(self.extrapolation_leads, dtype=np.int8),
            **micro,
        }

    def copy(self) -> SolverState:
        """An independent copy, through the checkpoint arrays (exactly what a restart sees)."""
        return SolverState.from_arrays(self.to_arrays())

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
            previous_multipliers=np.array(arrays["previous_multipliers"], dtype=float)
            if "previous_multipliers" in arrays
            else None,
            extrapolation_leads=bool(np.asarray(arrays.get("extrapolation_leads", 0))[()]),
            micro_gradient=np.array(arrays.get("micro_gradient", np.zeros(0)), dtype=float),
        )


@dataclass
class StepRecord:
    """History of one converged step.

    residuals, energies: per Newton iterate (relative residual, relative energy; energies[0] = 1; with the
        tangent predictor entry 0 is its iterate, the converged state at the new load, with energy 0, and
        energies[1] = 1).
    boundary_forces: name -> (2,) sum of internal nodal forces over the named node set (the reaction of
        the supports plus the external load applied on those nodes).
    mean_cauchy: (2, 2) volume average of the Cauchy stress over the current configuration.
    evaluations: material evaluations of this step (all attempts); cuts: failed attempts before success.
    noise_floor: the step was accepted at its best iterate (NewtonSettings.acceptable_residual).
    floor: the measured residual floor of the accepted iterate (fem.acceptance; 0 when the material
        measures no noise); floor_converged: it was converged at that floor (NewtonSettings.floor_multiple).
    stabilising: the relative norm of the stabilising force the step was converged with (its imbalance
        without it; 0: not stabilised, NewtonSettings.stabilisation); stabilising_work: that force's work
        over the step; work: the converged internal forces' work f_int . du over the step's increment.
    imbalance: a stabilised step's true relative residual, of the material alone (its springs' force left
        out; None: the last of ``residuals`` is it). ``residual`` is always the true one.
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
    floor: float = 0.0
    floor_converged: bool = False
    stabilising: float = 0.0
    stabilising_work: float = 0.0
    work: float = 0.0
    imbalance: float | None = None

    @property
    def residual(self) -> float:
        """The committed state's true relative residual (a stabilised step's springs left out)."""
        if self.imbalance is not None:
            return self.imbalance
        return self.residuals[-1] if self.residuals else float("nan")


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
