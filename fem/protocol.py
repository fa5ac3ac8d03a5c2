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
    ``holds_earlier_tangent() -> bool`` says, without dropping it, whether the tangent it holds was measured in
    an earlier step (the solver tries a failed last attempt again with the fresh tangent only then: one that
    ran on the fresh tangent would fail again bit for bit). A material whose committed states may move by
    themselves at a fixed F (a DEM REV collapsing past its peak) may offer ``settle_committed() -> bool``:
    asked after a step's first failed attempt (reverted), it lets those states run on at rest before the
    next attempt's trials and says whether it will (False: nothing to settle, or settled in this step
    already); the solver then tries the same increment again before it cuts.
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


def _ask(material, method: str) -> bool:
    """The answer of the material's optional method ``method() -> bool`` (see Material); False without it."""
    answer = getattr(material, method, None)
    return bool(answer()) if callable(answer) else False


def tangent_at_hand(material) -> bool:
    """Whether the material's tangent at its committed state costs no further evaluation: it carries no tangent
    from step to step (an analytic one, without ``holds_earlier_tangent``) or it holds one now."""
    holds = getattr(material, "holds_earlier_tangent", None)
    return not callable(holds) or bool(holds())


def forget_tangent(material) -> bool:
    """Ask a material holding a tangent from earlier steps to drop it; whether it did."""
    return _ask(material, "forget_tangent")


def settle_committed(material) -> bool:
    """Ask a material to let its committed states that move by themselves run on at rest; whether it will."""
    return _ask(material, "settle_committed")


def holds_earlier_tangent(material) -> bool:
    """Whether the material holds a tangent measured in an earlier step."""
    return _ask(material, "holds_earlier_tangent")
