"""Verification materials with exact tangents: compressible Neo-Hookean, Saint Venant-Kirchhoff, a
wrapper adding a uniform initial Cauchy stress, and an axially softening law for localisation tests.
Plane strain; the hyperelastic ones are stateless (commit/revert are no-ops).
Arrays: F (n_gp, 2, 2), P (n_gp, 2, 2), A (n_gp, 2, 2, 2, 2) = dP_iJ/dF_kL.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy import ndarray

from .assembly import det2, inv2
from .errors import SettingsError
from .protocol import Material

I2 = np.eye(2)
# delta_ik delta_JL: the derivative of F_iJ with respect to F_kL.
IDENTITY4 = np.einsum("ik,JL->iJkL", I2, I2)


def _positive(name: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0:
        raise SettingsError(f"{name} must be finite and > 0, got {value!r}")


def _check_F(F: ndarray) -> ndarray:
    F = np.asarray(F, dtype=float)
    if F.ndim != 3 or F.shape[1:] != (2, 2):
        raise SettingsError(f"F must have shape (n_gp, 2, 2), got {F.shape}")
    return F


@dataclass(frozen=True)
class NeoHookean:
    """W = mu/2 (tr C - 2) - mu ln J + lam/2 (ln J)^2; P = mu (F - F^-T) + lam ln J F^-T.

    NaN where J <= 0 (a failed evaluation for the solver).
    """

    mu: float
    lam: float

    def __post_init__(self):
        _positive("mu", self.mu)
        if not np.isfinite(self.lam) or self.lam < 0:
            raise SettingsError(f"lam must be finite and >= 0, got {self.lam!r}")

    def evaluate(self, F: ndarray, tangent: bool = True) -> tuple[ndarray, ndarray | None]:
        F = _check_F(F)
        J = det2(F)
        with np.errstate(invalid="ignore", divide="ignore"):
            log_J = np.where(J > 0, np.log(np.where(J > 0, J, 1.0)), np.nan)
        Finv = inv2(F)  # Finv[g, J, i]
        FinvT = np.swapaxes(Finv, 1, 2)
        P = self.mu * (F - FinvT) + (self.lam * log_J)[:, None, None] * FinvT
        if not tangent:
            return P, None
        A = (
            self.mu * IDENTITY4
            + self.lam * np.einsum("gJi,gLk->giJkL", Finv, Finv)
            + (self.mu - self.lam * log_J)[:, None, None, None, None] * np.einsum("gJk,gLi->giJkL", Finv, Finv)
        )
        return P, A

    def commit(self) -> None:
        """Stateless."""

    def revert(self) -> None:
        """Stateless."""


@dataclass(frozen=True)
class SaintVenantKirchhoff:
    """S = lam tr(E) I + 2 mu E with E = (C - I)/2; P = F S. Give (E, nu) or (lam, mu)."""

    lam: float | None = None
    mu: float | None = None
    E: float | None = None
    nu: float | None = None

    def __post_init__(self):
        if self.E is not None or self.nu is not None:
            if self.E is None or self.nu is None or self.lam is not None or self.mu is not None:
                raise SettingsError("give either (E, nu) or (lam, mu), got a mix of them")
            _positive("E", self.E)
            if not -1.0 < self.nu < 0.5:
                raise SettingsError(f"nu must lie in (-1, 0.5), got {self.nu!r}")
            object.__setattr__(self, "lam", self.E * self.nu / ((1 + self.nu) * (1 - 2 * self.nu)))
            object.__setattr__(self, "mu", self.E / (2 * (1 + self.nu)))
        if self.lam is None or self.mu is None:
            raise SettingsError(f"give either (E, nu) or (lam, mu), got lam={self.lam}, mu={self.mu}")
        _positive("mu", self.mu)

    def evaluate(self, F: ndarray, tangent: bool = True) -> tuple[ndarray, ndarray | None]:
        F = _check_F(F)
        E = 0.5 * (np.einsum("gkI,gkJ->gIJ", F, F) - I2)
        S = self.lam * np.trace(E, axis1=1, axis2=2)[:, None, None] * I2 + 2 * self.mu * E
        P = F @ S
        if not tangent:
            return P, None
        C = self.lam * np.einsum("MJ,NL->MJNL", I2, I2) + self.mu * (
            np.einsum("MN,JL->MJNL", I2, I2) + np.einsum("ML,JN->MJNL", I2, I2)
        )
        A = np.einsum("ik,gJL->giJkL", I2, S) + np.einsum("giM,MJNL,gkN->giJkL", F, C, F)
        return P, A

    def commit(self) -> None:
        """Stateless."""

    def revert(self) -> None:
        """Stateless."""


@dataclass(frozen=True)
class Prestressed:
    """Adds a uniform initial Cauchy stress: P = P_material(F) + J sigma0 F^-T (exact tangent).

    At F = I this gives P = P_material(I) + sigma0, so a reference state with P_material(I) = 0 carries
    the prestress sigma0 (e.g. -p0 I for an isotropically consolidated sample).
    """

    material: Material
    cauchy0: ndarray

    def __post_init__(self):
        sigma0 = np.asarray(self.cauchy0, dtype=float)
        if sigma0.shape != (2, 2):
            raise SettingsError(f"cauchy0 must have shape (2, 2), got {sigma0.shape}")
        object.__setattr__(self, "cauchy0", sigma0)

    def evaluate(self, F: ndarray, tangent: bool = True) -> tuple[ndarray, ndarray | None]:
        F = _check_F(F)
        P, A = self.material.evaluate(F, tangent)
        J = det2(F)
        Finv = inv2(F)
        extra = J[:, None, None] * np.einsum("im,gJm->giJ", self.cauchy0, Finv)
        if not tangent:
            return P + extra, None
        dJ = np.einsum("gLk,giJ->giJkL", Finv, extra)
        dFinvT = -J[:, None, None, None, None] * np.einsum("im,gJk,gLm->giJkL", self.cauchy0, Finv, Finv)
        return P + extra, A + dJ + dFinvT

    def commit(self) -> None:
        self.material.commit()

    def revert(self) -> None:
        self.material.revert()


class AxialSoftening:
    """A one-dimensional softening law in the axial strain e = F_00 - 1, for localisation tests.

    P_00 = s(e) on loading (e above the largest committed strain kappa), s(kappa) + E (e - kappa) on
    unloading; every other entry P_iJ = lateral (F_iJ - delta_iJ), uncoupled, so that a strip pulled
    along x with free long sides is a bar. The backbone s: E e up to e_y = yield_stress / E, then a
    tangent going linearly from E to ``softening`` H < 0 over the strain ``transition`` (the peak inside
    it: s is C^1), then the straight softening branch of slope H. ``weakness`` (n_gp,), when given,
    scales yield_stress per Gauss point (an imperfection). State: kappa (n_gp,), committed by commit().
    """

    def __init__(
        self,
        E: float,
        yield_stress: float,
        softening: float,
        transition: float,
        lateral: float,
        weakness: ndarray | None = None,
    ):
        for name, value in (("E", E), ("yield_stress", yield_stress), ("transition", transition)):
            _positive(name, value)
        _positive("lateral", lateral)
        if not np.isfinite(softening) or softening >= 0:
            raise SettingsError(f"softening must be finite and < 0, got {softening!r}")
        self.E, self.yield_stress, self.H = float(E), float(yield_stress), float(softening)
        self.transition, self.lateral = float(transition), float(lateral)
        self.weakness = None if weakness is None else np.asarray(weakness, dtype=float)
        self.kappa: ndarray | None = None
        self._trial: ndarray | None = None

    def backbone(self, e: ndarray) -> tuple[ndarray, ndarray]:
        """s(e) and s'(e) of the loading curve at strains e (n_gp,)."""
        e_y = self.yield_stress / self.E * (1.0 if self.weakness is None else self.weakness)
        E, H, d = self.E, self.H, self.transition
        t = np.clip(e - e_y, 0.0, d)  # the strain spent in the transition
        beyond = np.maximum(e - e_y - d, 0.0)
        s = E * np.minimum(e, e_y) + E * t + (H - E) * t**2 / (2 * d) + H * beyond
        slope = np.where(e <= e_y, E, np.where(e >= e_y + d, H, E + (H - E) * t / d))
        return s, slope

    def evaluate(self, F: ndarray, tangent: bool = True) -> tuple[ndarray, ndarray | None]:
        F = _check_F(F)
        e = F[:, 0, 0] - 1.0
        kappa = np.zeros(len(F)) if self.kappa is None else self.kappa
        loading = e >= kappa
        s_e, slope_e = self.backbone(e)
        s_k, _ = self.backbone(kappa)
        self._trial = np.maximum(kappa, e)
        P = self.lateral * (F - I2)
        P[:, 0, 0] = np.where(loading, s_e, s_k + self.E * (e - kappa))
        if not tangent:
            return P, None
        A = np.broadcast_to(self.lateral * IDENTITY4, (len(F), 2, 2, 2, 2)).copy()
        A[:, 0, 0, 0, 0] = np.where(loading, slope_e, self.E)
        return P, A

    def commit(self) -> None:
        """The last evaluation's strains become the committed history."""
        if self._trial is not None:
            self.kappa = self._trial.copy()

    def revert(self) -> None:
        """Back to the committed history (the trial is dropped)."""
        self._trial = None
