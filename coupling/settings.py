"""The numerical settings of a DemMaterial (``DemSettings``), each value validated when it is made.

Runtime resources (the pool, its workers, the REV cache, seeds) and a checkpoint's restored state are not
settings: they stay keyword arguments of ``coupling.DemMaterial``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coupling import tangent as tangents
from coupling.errors import CouplingSettingsError
from coupling.selective import SelectiveSettings

#: What ``rest_tangent`` may be.
REST_TANGENTS = ("elastic", "strategy")
#: When committed states settle: before every step's trials, or only when fem asks after a failed attempt.
SETTLE_WHEN = ("step", "failure")


@dataclass(frozen=True)
class DemSettings:
    """How a DemMaterial measures stresses and tangents with its REVs (paper eq. 6 and alternatives)."""

    tangent: str = "forward"
    """The tangent strategy (coupling.tangent.STRATEGIES): "forward" (paper eq. 6), "central", "modified" (forward
    perturbation at the first tangent of a step only), "lagged" (the forward tangent of a step reused, predictor
    included, through the next tangent.LAGGED_STEPS - 1 steps; a step cut drops it), "secant" (a forward tangent
    measured once, then updated by Broyden's rule from every evaluation's increment and stress, across steps; a
    step cut drops it), or "elastic" (YADE's contact stiffness, no extra run)."""
    delta: float | None = None
    """[- (entry of F)] The perturbation of F of the finite-difference tangents; None: coupling.DEFAULT_DELTA."""
    dedupe: bool = True
    """Identical (state, increment) pairs run once: points of equal state key and increment get their first
    point's answer whichever worker computed them (coupling.identity: YADE's rare round-off alternative in one
    worker split a homogeneous field otherwise)."""
    increment_quantum: float | None = 2.0**-40
    """[- (entry of F)] Increments of F are rounded to multiples of this power of two before they reach the
    REVs (2^-40, about 1e-12, far below the DEM stress noise of ~1e-4), so Gauss points whose F agree to
    round-off (every point of a homogeneous test: the FEM computes their F through different shape-function
    derivatives) receive bitwise-equal increments and share their runs. The material's committed F is the
    FEM's F, so the zero increment of an unchanged iterate stays exactly zero; the REV's own F differs from it
    by the roundings (<= 2^-41 per step). None: no rounding."""
    max_increment: float = 0.05
    """[- (entry of F)] The largest |dF| entry a REV is asked to follow in one run. A Newton iterate beyond it
    (diverging) raises fem's MaterialFailure: the solver cuts the step instead of spending minutes on a
    meaningless increment."""
    rest_tangent: str = "elastic"
    """The tangent asked for when every increment is exactly zero (fem's tangent predictor evaluates the
    committed state itself): "elastic" takes the affine contact stiffness (no run, positive definite);
    "strategy" perturbs as for any other iterate. A one-sided perturbation of a sample at rest under a
    deviatoric stress measures one branch of an incrementally non-linear response: nearly zero stiffness in the
    direction of plastic flow, a nearly singular predictor (measured: a drained biaxial at 400 discs asked its
    REVs for |dF| ~ 0.1 in the second step). An upper bound predicts too little, safely."""
    drift_floor: bool = False
    """For a spec without relaxation, each point's ``stress_noise`` is its committed state's drift over
    min_steps at dF = 0 (one more run per committed state and step, coupling.store), read by
    fem.NewtonSettings.floor_acceptance and floor_multiple; otherwise (or False) the relaxation's noise (0
    without relaxation)."""
    settle_drift: float = 0.0
    """[- (fraction of |P|)] > 0 (a spec without relaxation): a committed state whose drift exceeds this
    fraction of its largest |P| entry runs on at its fixed F (the drift run's end becomes the committed state)
    before the step's trials start from it: a collapsing REV does part of its collapse at rest instead of in
    Newton's residual (coupling.settling.Settling.settle). 0: never."""
    settle_windows: int = 1
    """[windows of min_steps] A settling runs on for up to this many windows, while the last window still
    drifted by more than settle_drift (1: one window)."""
    settle_when: str = "step"
    """With settle_drift > 0: "step" settles the drifting committed states before every step's trials;
    "failure" only once fem asks after a step's first failed attempt (fem.protocol.settle_committed), so that
    a step that converges runs no drift window, and a homogeneous sample creeping past its peak is not relaxed
    after every step."""
    step_chord: bool = False
    """With tangent "secant", each commit makes one more Broyden update of the held tangent, by the step's
    chord: from the step's start (its zero-increment trial, the settled state's P, else the committed P) to the
    committed increment and P. The next step's tangent predictor then maps a step's increment with the response
    of the last whole step, not with the slope of its last small correction (paper-size rough case: a pre-peak
    step took 2 iterates instead of 3). False: the within-step updates only."""
    selective: SelectiveSettings | None = None
    """The selective two-scale (coupling.selective); enabled, a Gauss point whose response is linear rests (its
    stress predicted from its last tangent, no REV run) until its indicator or a verification wakes it. None:
    every REV runs on every evaluation."""

    def __post_init__(self) -> None:
        tangents.check_strategy(self.tangent)
        if self.delta is not None and not (_number(self.delta) and np.isfinite(self.delta) and self.delta > 0):
            raise CouplingSettingsError(f"delta must be a positive finite number, got {self.delta!r}")
        _flag(self.dedupe, "dedupe")
        if self.increment_quantum is not None:
            quantum = self.increment_quantum
            exponent = np.log2(quantum) if _number(quantum) and quantum > 0 else np.nan
            if not (np.isfinite(exponent) and exponent == round(exponent) and -60 <= exponent <= -20):
                raise CouplingSettingsError(
                    f"increment_quantum must be a power of two between 2^-60 and 2^-20, got {quantum!r}"
                )
        if not (_number(self.max_increment) and np.isfinite(self.max_increment) and self.max_increment > 0):
            raise CouplingSettingsError(f"max_increment must be a positive finite number, got {self.max_increment!r}")
        if self.rest_tangent not in REST_TANGENTS:
            raise CouplingSettingsError(f"rest_tangent must be 'elastic' or 'strategy', got {self.rest_tangent!r}")
        _flag(self.drift_floor, "drift_floor")
        if not (_number(self.settle_drift) and np.isfinite(self.settle_drift) and self.settle_drift >= 0):
            raise CouplingSettingsError(f"settle_drift must be finite and >= 0, got {self.settle_drift!r}")
        windows = self.settle_windows
        if not isinstance(windows, int | np.integer) or isinstance(windows, bool) or windows < 1:
            raise CouplingSettingsError(f"settle_windows must be an int >= 1, got {windows!r}")
        if self.settle_when not in SETTLE_WHEN:
            raise CouplingSettingsError(f"settle_when must be one of {SETTLE_WHEN}, got {self.settle_when!r}")
        _flag(self.step_chord, "step_chord")
        if self.step_chord and self.tangent != "secant":
            raise CouplingSettingsError(
                f"step_chord updates the held secant tangent: expected tangent 'secant', got {self.tangent!r}"
            )
        if self.selective is not None and not isinstance(self.selective, SelectiveSettings):
            raise CouplingSettingsError(
                f"selective must be a coupling.selective.SelectiveSettings or None, got {self.selective!r}"
            )

    @property
    def perturbation(self) -> float:
        """[- (entry of F)] The delta the finite-difference tangents perturb F by (delta, else the default)."""
        return float(tangents.DEFAULT_DELTA if self.delta is None else self.delta)


def _number(value) -> bool:
    """Whether ``value`` is a real number (bool is not one)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def _flag(value, name: str) -> None:
    """Refuse a ``name`` that is not True or False."""
    if not isinstance(value, bool | np.bool_):
        raise CouplingSettingsError(f"{name} must be True or False, got {value!r}")
