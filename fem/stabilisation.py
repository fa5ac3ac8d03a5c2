"""A step's stabilising force (NewtonSettings.stabilisation): each free DOF tied to its committed value by a
spring, for the steps where a local collapse of the material leaves no equilibrium that Newton can reach
(a DEM REV that loses its stress at a fixed F).

The stabilised residual is r(x) + k (x - x_n), with one spring stiffness k = c mean_i |K_ii| for every free
DOF: K the operator at the committed state x_n (the predictor's), c the dimensionless factor. One stiffness
for all, not each DOF's own diagonal: a DOF whose stiffness the collapse took away (every Gauss point
around it dead) is held too, where its own diagonal, 0, would leave the operator singular; the DOFs that
keep their stiffness are barely held (k is a fraction c of a typical one). Newton converges that residual;
the springs' force k (x - x_n) is the imbalance the step leaves (its relative norm: StepRecord.stabilising),
and its work k |x - x_n|^2 what the stabilisation took out of the step (StepRecord.stabilising_work, against
StepRecord.work). It is the automatic stabilisation of implicit finite-element codes for local
instabilities (a damping force on an artificial mass, here uniform), applied only to a step's last attempt,
where the run would otherwise stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy import ndarray


@dataclass(frozen=True)
class Stabilisation:
    """The springs of one attempt: their stiffness and the committed free DOFs ``origin`` (n_free,)."""

    stiffness: float
    origin: ndarray

    @classmethod
    def of(cls, factor: float, operator: sp.spmatrix, free: ndarray, committed: ndarray) -> Stabilisation:
        """factor c times the mean |K_ii| over the free DOFs ``free`` (n_free,) of the operator K (n_dofs,
        n_dofs) at the committed displacement (n_dofs,)."""
        diagonal = np.abs(operator.diagonal()[free])
        return cls(factor * float(np.mean(diagonal)), np.array(committed[free], dtype=float))

    def force(self, x: ndarray) -> ndarray:
        """The springs' force (n_free,) at the free DOFs x (n_free,)."""
        return self.stiffness * (x - self.origin)

    def work(self, x: ndarray) -> float:
        """What the springs take out over the step from ``origin`` to x (n_free,): their force at x times the
        step's displacement, as a damper's whose force is that of the step's end (backward Euler)."""
        return float(np.dot(self.force(x), x - self.origin))

    def stiffen(self, operator: sp.spmatrix, free: ndarray) -> sp.csr_matrix:
        """The operator (n_dofs, n_dofs) with the springs' stiffness added on the free DOFs ``free`` (n_free,)."""
        diagonal = np.zeros(operator.shape[0])
        diagonal[free] = self.stiffness
        return (operator + sp.diags(diagonal)).tocsr()
