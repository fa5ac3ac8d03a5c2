"""The unknown vector of a discretisation: the displacement u (dof = 2 node + component) and, with a
second-gradient regularisation, the micro-gradient v after it, with the constraint rows over both.

Without a regularisation every array here is the compiled conditions' own (the same objects), so the plain
discretisation computes exactly what it computed before the layout existed. With one, the weak link
v = Grad u adds 4 rows per element to the constraint matrix: its multipliers, the lambda_iJ of the mixed
element, are appended to those of the ties and linear constraints and go through the same saddle-point
solve. The v unknowns are never prescribed (free), their boundary condition is the natural one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy import ndarray

from .boundary import CompiledConditions
from .second_gradient import MicroGradient

# The equations of v (K_v v - B_v^T lambda = 0) are linear: after one full Newton correction they hold to
# round-off, as the constraint rows do.
LINEAR_TOLERANCE = 1e-10


@dataclass
class Unknowns:
    """Newton's unknowns over u and v.

    Attributes:
        n_u: displacement DOFs (2 n_nodes); n: all unknowns (n_u + n_v).
        free: (n_free,) free unknowns, the free u DOFs first, then every v unknown; fixed: (n_fixed,) the
            Dirichlet DOFs of u.
        C: (n_constraints, n) the ties' and linear constraints' rows, then the weak link's;
        C_free, C_fixed: its columns of the free and fixed unknowns. field: the micro-gradient (or None).
        n_free_u: the free u DOFs (the first entries of ``free``).
    """

    bc: CompiledConditions
    field: MicroGradient | None
    n_u: int
    n: int
    free: ndarray
    fixed: ndarray
    C: sp.csr_matrix
    n_free_u: int

    @classmethod
    def of(cls, bc: CompiledConditions, field: MicroGradient | None) -> Unknowns:
        """The layout of the compiled conditions ``bc``, extended by the micro-gradient ``field`` if any."""
        n_u = bc.n_dofs
        if field is None:
            return cls(bc, None, n_u, n_u, bc.free, bc.fixed, bc.C, len(bc.free))
        n = n_u + field.n_v
        free = np.concatenate([bc.free, n_u + np.arange(field.n_v)])
        C = sp.vstack([sp.hstack([bc.C, sp.csr_matrix((bc.C.shape[0], field.n_v))]), field.constraint(n_u)])
        return cls(bc, field, n_u, n, free, bc.fixed, C.tocsr(), len(bc.free))

    def __post_init__(self):
        self.C_free = self.C[:, self.free].tocsr()
        self.C_fixed = self.C[:, self.fixed].tocsr()

    @property
    def n_constraints(self) -> int:
        return self.C.shape[0]

    @property
    def n_v(self) -> int:
        return self.n - self.n_u

    def constraint_rhs(self, lam: float) -> ndarray:
        """Right-hand sides (n_constraints,) of C z = d(lam): the conditions' own, then zeros for the link."""
        d = self.bc.constraint_rhs(lam)
        return d if self.field is None else np.concatenate([d, np.zeros(self.n_constraints - len(d))])

    def extend(self, u_vector: ndarray, v_vector: ndarray | None = None) -> ndarray:
        """The unknown vector (n,) of a vector over u (n_u,) and one over v (n_v,; zeros when None); the
        u vector itself without a field."""
        if self.field is None:
            return u_vector
        return np.concatenate([u_vector, np.zeros(self.n_v) if v_vector is None else v_vector])

    def of_state(self, state) -> ndarray:
        """The unknown vector (n,) of a SolverState: a copy of its displacement, then its micro-gradient."""
        return self.extend(state.displacement.reshape(-1).copy(), state.micro_gradient)

    def extend_matrix(self, K_u: sp.spmatrix, K_v: sp.spmatrix | None = None) -> sp.csr_matrix:
        """The operator (n, n) of a block over u (n_u, n_u) and one over v (n_v, n_v; zero when None)."""
        if self.field is None:
            return K_u
        K_v = sp.csr_matrix((self.n_v, self.n_v)) if K_v is None else K_v
        return sp.block_diag((K_u, K_v), format="csr")

    def link_force(self, mu: ndarray) -> ndarray:
        """The forces (n_u,) on u of the weak link's multipliers, the last rows' of mu (n_constraints,)."""
        n_plain = self.bc.C.shape[0]
        return self.C[n_plain:, : self.n_u].T @ mu[n_plain:]

    def split(self, z: ndarray) -> tuple[ndarray, ndarray]:
        """u (n_u,) and v (n_v,) of an unknown vector z (n,) (views)."""
        return z[: self.n_u], z[self.n_u :]

    def auxiliary_hold(self, r: ndarray, R_free: ndarray, z: ndarray) -> bool:
        """Whether the v equations hold at the unknowns z (n,): their entries of the residual r (n_free,) at
        round-off of the forces R_free (n_free,) and constraint forces they balance, or of max K_vv |v| (a
        uniform v has no force at all; True without a field)."""
        if self.field is None:
            return True
        own, forces = r[self.n_free_u :], R_free[self.n_free_u :]
        v = self.field.force_scale(self.split(z)[1])
        scale = max(np.linalg.norm(forces), np.linalg.norm(own - forces), v, 1e-300)
        return bool(np.linalg.norm(own) <= LINEAR_TOLERANCE * scale or not np.any(own))
