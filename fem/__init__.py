"""fem: a standalone NumPy/SciPy quasi-static finite-strain (total Lagrangian) FEM.

It never imports YADE or ``coupling``: materials are arguments honouring the Material protocol
(``fem.protocol.Material``). Modules: ``elements`` (Q4/Q8/Q9, Gauss rules), ``mesh``, ``assembly``
(vectorised kernels), ``boundary`` (conditions and loads), ``materials`` (verification materials),
``problem`` (the problem and the records of a solve), ``settings``, ``discretisation`` (residual, tangent,
constrained solves), ``measures`` (relative residual, trust-region step), ``second_gradient`` (the
regularisation and its micro-gradient field), ``unknowns`` (u and v, the constraint rows over both),
``localisation`` (band width), ``iterates`` (an iterate and what it carries), ``newton`` (Newton over callables,
convergence test), ``acceptance`` (noise-floor acceptance), ``stabilisation``, ``solver`` (load stepping
with step cutting), ``observer`` (the events a solve tells an observer), ``tangent_check``, ``output`` (XDMF).
"""

from .errors import ConvergenceError, FemError
from .tangent_check import TangentCheck, check_tangent

__all__ = ["ConvergenceError", "FemError", "TangentCheck", "check_tangent"]
