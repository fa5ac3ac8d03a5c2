"""The Material protocol: the seam between ``fem`` and any constitutive model (hyperelastic, DEM REV)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from numpy import ndarray


@runtime_checkable
class Material(Protocol):
    """A material seen by the solver at every Gauss point.

    Path dependence lives behind this protocol: ``evaluate`` computes a trial response measured from
    the last committed state, ``commit`` makes the last evaluated F the committed state, ``revert``
    forgets every trial since the last commit (step cutting). A material may also offer
    ``stress_noise() -> (n_gp, 2, 2) | None``, how uncertain its last P is (a DEM REV's relaxed stress
    still moves): the discretisation assembles it into the iterate's measured floor (fem.acceptance).
    A material that carries a tangent from step to step (a secant update) may offer ``forget_tangent() ->
    bool``, which drops it and says whether it held one: the tangent predictor asks when the response that
    tangent predicts leaves the trust region, and predicts again with the material's fresh tangent. With it
    ``holds_tangent() -> bool`` says, without dropping it, whether the next tangent asked is a held one (the
    solver tries a failed last attempt again with the fresh tangent only if it ran on a held one).
    """

    def evaluate(self, F: ndarray, tangent: bool = True) -> tuple[ndarray, ndarray | None]:
        """Trial first Piola-Kirchhoff stress for total deformation gradients F.

        Args:
            F: (n_gp, 2, 2) total deformation gradients, F[g, i, J] = dx_i / dX_J.
            tangent: also return the two-point tangent.

        Returns:
            P (n_gp, 2, 2) and A (n_gp, 2, 2, 2, 2) with A[g, i, J, k, L] = dP_iJ / dF_kL
            (no symmetry assumed), or None instead of A when tangent is False.
        """
        ...

    def commit(self) -> None:
        """The last evaluated F becomes the committed state."""
        ...

    def revert(self) -> None:
        """Forget trial states; back to the committed state."""
        ...


def forget_tangent(material) -> bool:
    """Ask a material holding a tangent from earlier steps to drop it (its optional ``forget_tangent() ->
    bool``, see Material); whether it did (False for a material without the method)."""
    forget = getattr(material, "forget_tangent", None)
    return bool(forget()) if callable(forget) else False


def holds_tangent(material) -> bool:
    """Whether the material's next tangent is one held from earlier steps (its optional ``holds_tangent()``; a
    material that can ``forget_tangent`` but does not say is taken to hold one, one without either not)."""
    holds = getattr(material, "holds_tangent", None)
    if callable(holds):
        return bool(holds())
    return callable(getattr(material, "forget_tangent", None))
