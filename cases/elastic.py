"""The elastic check of a case (``[material] kind = "elastic"``, ``--material elastic``): the mesh and its
boundary conditions solved in a second with fem's Neo-Hookean law in place of the REVs, no YADE.

The law carries the consolidated REV's stress (fem.materials.Prestressed, Cauchy = -sigma0 I at F = I), so
the reference state, the loads and the run folder are those of the FEM x DEM run; only the law differs.
Its moduli, unless the case gives them, are the Voigt (affine) estimate of a disc packing with normal
contact stiffness k_n = kappa sigma0 and tangential k_t = kt_kn k_n, at coordination number z and solid
fraction phi: averaging the contact stiffness over isotropic contact directions in 2D gives

    K = z phi k_n / (2 pi),    G = z phi (k_n + k_t) / (4 pi)

(per unit thickness, the REV's units). z = 4 and phi = 0.8 stand for a dense packing; the affine estimate
is stiffer than the REV (which rearranges), so this checks where a mesh is loaded and how, not how much
it deforms.
"""

from __future__ import annotations

import math

import numpy as np

from coupling.protocol import CallStats, MaterialStats
from fem.materials import NeoHookean, Prestressed

#: The packing the moduli's estimate assumes: coordination number and solid fraction of a dense 2D packing.
COORDINATION = 4.0
SOLID_FRACTION = 0.8


def moduli(case) -> tuple[float, float]:
    """(K, G): the case's [material] bulk and shear moduli times sigma0, else the Voigt estimate above."""
    spec, chosen = case.rev_spec, case.material
    kn = spec.kappa * spec.sigma0
    density = COORDINATION * SOLID_FRACTION / math.pi
    K = chosen.bulk_modulus * spec.sigma0 if chosen.bulk_modulus is not None else density * kn / 2
    G = chosen.shear_modulus * spec.sigma0 if chosen.shear_modulus is not None else density * kn * (1 + spec.kt_kn) / 4
    return K, G


class ElasticCheck:
    """fem's prestressed Neo-Hookean law at every Gauss point, with what a run's recorder asks of a
    material (coupling.recorder.Checkpointable): no REV, so no void ratio (NaN), no REV runs, no states."""

    def __init__(self, case, n_gauss_points: int):
        K, G = moduli(case)
        # Plane strain Neo-Hookean: the small-strain bulk modulus is lam + mu.
        self.law = Prestressed(NeoHookean(mu=G, lam=max(K - G, 0.0)), -case.sigma0 * np.eye(2))
        self.n_gauss_points = n_gauss_points
        self.committed_F = np.tile(np.eye(2), (n_gauss_points, 1, 1))
        self.void_ratio = np.full(n_gauss_points, np.nan)
        self.stats = MaterialStats(CallStats(), CallStats(), [CallStats()])
        self._trial_F = self.committed_F

    def evaluate(self, F: np.ndarray, tangent: bool = True):
        """P (n_gp, 2, 2) and, when asked, the tangent A (n_gp, 2, 2, 2, 2) at F (n_gp, 2, 2)."""
        self._trial_F = np.array(F, dtype=float)
        return self.law.evaluate(F, tangent)

    def commit(self) -> None:
        self.committed_F = self._trial_F
        self.law.commit()

    def revert(self) -> None:
        self._trial_F = self.committed_F
        self.law.revert()

    def export_states(self) -> tuple[dict[int, str], dict[str, bytes]]:
        return {}, {}

    def tangent_memory(self) -> dict[str, np.ndarray]:
        return {}

    def close(self) -> None:
        """Nothing to stop (a DemMaterial stops its workers)."""
