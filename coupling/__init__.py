"""coupling: one YADE REV per Gauss point as a ``fem`` Material (paper section 2.2, eqs. 5-6)."""

from coupling.material import DemMaterial
from coupling.pools import InProcessPool, ProcessPool, make_pool
from coupling.protocol import MaterialStats
from coupling.settings import DemSettings
from coupling.tangent import DEFAULT_DELTA, STRATEGIES

__all__ = [
    "DEFAULT_DELTA",
    "STRATEGIES",
    "DemMaterial",
    "DemSettings",
    "InProcessPool",
    "MaterialStats",
    "ProcessPool",
    "make_pool",
]
