"""Settings of the solve: Newton's iterations (``NewtonSettings``) and the load stepping (``Stepping``)."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from .errors import require

CRITERIA = ("both", "residual", "energy", "either")
PREDICTORS = ("dirichlet", "extrapolate", "nearer", "tangent")
LINE_SEARCH_RULES = ("energy", "residual")
RESIDUAL_NORMS = ("total", "per_direction")
#: [- (load factor)] The smallest increment of a Stepping that sets neither min_increment nor max_cuts.
DEFAULT_MIN_INCREMENT = 1e-4


@dataclass(frozen=True)
class NewtonSettings:
    """Newton-Raphson settings.

    Convergence (``criterion``): "both" needs relative residual <= residual_tolerance and relative energy
    <= energy_tolerance; "residual", "energy", or "either" of them. The relative residual is
    |r_free| / max(|f_int|, |f_ext|) (``residual_norm`` "total", default), or with "per_direction" the
    largest over x and y of that ratio restricted to the direction's DOFs, each direction's force scale at
    least fem.discretisation.DIRECTION_SCALE_FLOOR of the total's (for tests whose lateral forces are a
    fraction of the axial ones: measured on the drained lubricated biaxial at 400 discs, a step converged
    at a total residual of 9.1e-3 left the lateral stress 2.6 % off sigma0, all of its residual lateral,
    README.md, "What a homogeneous test costs"); the relative energy is |du . r| / |du_0 . r_0| (first iterate of the
    step), so it is not tested at the first iterate: a predictor that already balances is converged.
    A residual_tolerance below the round-off floor of a relative residual (fem.newton.round_off_floor,
    4 eps sqrt(n_free)) cannot be met: the energy test alone then decides, with a warning per step.
    A step fails (and is cut) after max_iterations corrections, when the residual grows beyond
    divergence_factor times its first value, or on a failed material evaluation (NaN/inf, MaterialFailure,
    inverted Gauss point).
    predictor: "tangent" (default: the first iterate is the converged state itself; its tangent carries
    the prescribed increment into the interior through the linear solve, so a homogeneous problem stays
    homogeneous from the first iterate: what lets identical DEM Gauss points share their runs),
    "dirichlet" (previous u, prescribed increment on Dirichlet DOFs only: on a rough-ends block it
    inverted the first element row and made the solve 10x slower), or "extrapolate" (previous u and
    multipliers plus the last step's increments scaled to this one, then the Dirichlet values and the
    constraints, fem.predictor; the tangent predictor before the first step and after a step that was not
    easy, Stepping.easy_iterations: only a smooth response is a path to extrapolate along), or "nearer"
    (each step from whichever of the two, the extrapolation after an easy step or the tangent predictor,
    came nearer the last step's converged unknowns, fem.predictor: both are made at every step, neither
    costs a REV run with a held tangent, the one a step does not start from is not evaluated; an
    extrapolated start is corrected once by the tangent predictor's solve, which removes the imbalance it
    carries from the last step, before it may be accepted).
    tangent_on_demand: evaluate the stress alone first and ask for the tangent only when the iterate
    is not converged (for materials whose tangent costs extra work, such as the DEM perturbation
    tangent; a material that caches the stress of a repeated F pays nothing for the second call).
    line_search: backtracking with evaluate(tangent=False), at most line_search_max trials, by
    line_search_rule: "energy" (default) accepts s when |g(s)| <= line_search_tolerance |g(0)| for
    g(s) = du . r(u + s du), by secant steps towards the root of g, never beyond the trust region's limit
    (a root beyond it takes the limit), falling back on the tested s of smallest |g|; "residual" accepts
    the first s whose relative residual is below (1 - 1e-4 s) times the iterate's (Armijo on |r|), halving
    s otherwise, and falls back on the tested s of lowest residual (never an untested one). Measured on the
    rough-platen case: with a non-symmetric DEM tangent du is often no descent direction of du . r, so the
    energy rule refused steps that cut the residual by 15-44 %; the shipped cases use "residual".
    acceptable_residual: for materials whose stress is noisy on the scale of Newton's last corrections
    (a DEM REV): when an attempt fails (max_iterations, divergence, a failed evaluation) or its residual
    has made no real progress (below STALL_PROGRESS = 0.9 times the last progress) for stall_iterations
    iterates, the best iterate of the attempt is accepted if its relative residual is <= acceptable_residual
    (and its constraints hold); it is evaluated again (a material that caches repeated trials pays nothing)
    and the step is converged "at the noise floor" (StepRecord.noise_floor). None (default) never accepts
    such an iterate. A stalled attempt whose best residual is above acceptable_residual fails at once (the
    step is cut) instead of running on to max_iterations: measured on the rough-platen case, such attempts
    crawl at about 1 % per iterate for minutes and the half step converges in 4-5 iterates.
    trust_radius: the largest change of an entry of F (at any Gauss point) that one correction, or the
    predictor from the committed state, may make. A longer one is shortened to the largest step length
    that stays within it (a trust region around the iterate; line search then starts from that length),
    instead of a far iterate being refused by the material and the step cut. It bounds each correction,
    not F - F_committed: measured on the rough-platen case, a bound on the total increment pinned every
    correction at a length of 1e-16 once the predictor had put one Gauss point on it (the quick case's
    step 39, its iterates watched). None (default): no limit.
    refresh_below: when the trust region shortens the tangent predictor to a step length below this and
    the material held its tangent from earlier steps (``forget_tangent``, fem.protocol), that tangent is
    dropped and the predictor computed again with the material's fresh one (logged). Default 0.5 (a held
    tangent predicting at least twice the trust radius): measured past the peak of the lubricated test, a
    held secant tangent that had lost ellipticity split its 16 equal Gauss points apart (step length 0.45),
    and the cut steps that followed cost 59 % of the run's REV runs; on the rough quick case, refreshing
    at the step lengths 0.7-0.9 seen there cost 16 % more REV runs. 0: never.
    retry_fresh_tangent: when the last attempt of a step (the one after which the run would stop) fails and
    the material held its tangent from earlier steps, the same increment is tried once more with the
    material's fresh tangent (logged). An attempt that ran on the fresh one already (after a cut, or after
    its predictor's refresh) is not: it would fail again bit for bit. Default True: measured at paper size
    on the rough case, such an attempt failed at 6.82 % where a resume of the run, which starts from the
    fresh tangent, converged in 2 iterates and carried on.
    floor_multiple: convergence that knows the material's noise (a material with ``stress_noise``, such as
    the DEM REV: how much each relaxed P still moved at the end of its relaxation). The noise is assembled
    like the residual into a floor (Iterate.floor); an iterate after at least one correction is converged
    "at the measured floor" when its residual is <= floor_multiple x that floor, and <= acceptable_residual
    when set (the cap), and its last correction changed the unknowns by at most floor_correction x their
    change over the attempt. With it, a stalled attempt's best iterate is accepted only if it is below
    floor_multiple x its own floor too. None (default): the floor is recorded, never used.
    floor_acceptance: the last attempt of a step (no cut may follow it: the run would stop) may also keep its
    best iterate above acceptable_residual when its residual is <= floor_acceptance x its own measured floor
    and <= floor_acceptance_cap (the guard against keeping garbage): for a material whose stress moves by
    itself by more than the tolerance (a DEM REV collapsing past its peak), where no correction and no cut
    can balance the step. Only the last attempt: applied to every attempt it kept imbalance that cuts would
    have removed, step after step, and the paper-size rough run stopped earlier (5.41 % against 6.19 %).
    None (default): acceptable_residual alone decides.
    stabilisation: when the last attempt of a step (the run would stop) fails, it is made once more (logged)
    on the residual plus a stabilising force: springs of one stiffness, stabilisation x the mean |K_ii|,
    that tie each free DOF to its committed value (K the operator at the committed state; fem.stabilisation).
    It is converged on that residual; the springs' force is the imbalance left (StepRecord.stabilising),
    their work is recorded (StepRecord.stabilising_work, against StepRecord.work). For a material that
    collapses locally at a fixed F (a DEM REV losing its stress past its peak), where no cut balances the
    step. None (default): never.
    """

    residual_tolerance: float = 1e-8
    """[-] Converged when the relative residual |r_free| / max(|f_int|, |f_ext|) is at most this."""
    energy_tolerance: float = 1e-16
    """[-] Converged when the relative energy |du . r| / |du_0 . r_0| is at most this (not at a step's first
    iterate)."""
    max_iterations: int = 20
    """[iterations] Corrections an attempt may take before it fails (and the step is cut)."""
    line_search: bool = False
    """Backtrack along each correction (evaluating stresses only) by line_search_rule."""
    line_search_tolerance: float = 0.5
    """[-] The energy rule accepts a step length s when |du . r(u + s du)| <= this x |du . r(u)|."""
    line_search_max: int = 6
    """[trials] The most step lengths one line search tries."""
    line_search_rule: str = "energy"
    """energy (the tolerance above) or residual (the first s that lowers the relative residual, Armijo on |r|;
    else the tried s of lowest residual): for a non-symmetric tangent, whose du may be no descent direction
    of du . r."""
    divergence_factor: float = 1e4
    """[-] An attempt fails when its residual grows beyond this multiple of its first value."""
    criterion: str = "both"
    """Which tests converge an iterate: both, residual, energy or either."""
    predictor: str = "tangent"
    """A step's first iterate: tangent (the committed state's tangent carries the prescribed increment into
    the interior), dirichlet (the previous u, the increment on prescribed DOFs only), extrapolate (the last
    step's increment, scaled, after an easy step; else the tangent predictor) or nearer (whichever of the
    tangent predictor and the extrapolation, corrected once, came nearer the last step's converged state)."""
    tangent_on_demand: bool = False
    """Evaluate the stress alone first and ask for the tangent only when the iterate is not converged (for a
    material whose tangent costs extra runs)."""
    acceptable_residual: float | None = None
    """[-] An attempt that fails or stalls keeps its best iterate when its relative residual is at most this
    (converged at the noise floor); a stalled attempt above it is cut at once. Unset: never."""
    stall_iterations: int = 3
    """[iterations] Iterates without real progress (below 0.9 x the last progress) after which an attempt has
    stalled."""
    trust_radius: float | None = None
    """[- (entry of F)] The largest change of an entry of F at any Gauss point one correction (or the
    predictor) may make; a longer one is shortened. Unset: no limit."""
    refresh_below: float = 0.5
    """[- (step length)] When the trust region shortens the predictor below this length and the material holds
    a tangent from earlier steps, that tangent is dropped and the predictor made again with a fresh one; 0:
    never."""
    retry_fresh_tangent: bool = True
    """When a step's last attempt fails on a tangent held from earlier steps, try the same increment once more
    with the material's fresh tangent."""
    floor_multiple: float | None = None
    """[-] Converged "at the measured floor" when the residual is at most this multiple of the floor that the
    material's stress noise makes (and the last correction was small, floor_correction). Unset: the floor is
    recorded, never used."""
    floor_correction: float = 0.1
    """[-] With floor_multiple: the last correction may change the unknowns by at most this fraction of their
    change over the attempt."""
    floor_acceptance: float | None = None
    """[-] A step's last attempt may keep its best iterate above acceptable_residual when its residual is at
    most this multiple of its own measured floor (and at most floor_acceptance_cap). Unset: never."""
    floor_acceptance_cap: float = 0.1
    """[-] The largest relative residual floor_acceptance keeps."""
    residual_norm: str = "total"
    """total (one force scale for all DOFs) or per_direction (the largest of x and y, each relative to its own
    forces: for tests whose lateral forces are a fraction of the axial ones)."""
    stabilisation: float | None = None
    """[- (x mean |K_ii|)] When a step's last attempt fails, make it once more with springs of this stiffness
    tying each free DOF to its committed value; their force is the imbalance left, their work recorded.
    Unset: never."""

    def __post_init__(self):
        for name in ("residual_tolerance", "energy_tolerance", "divergence_factor", "line_search_tolerance"):
            value = getattr(self, name)
            require(np.isfinite(value) and value > 0, f"{name} must be finite and > 0, got {value!r}")
        for name in ("trust_radius", "floor_multiple", "floor_acceptance", "stabilisation"):
            value = getattr(self, name)
            if value is not None:
                require(np.isfinite(value) and value > 0, f"{name} must be None or finite and > 0, got {value!r}")
        require(
            isinstance(self.max_iterations, int) and self.max_iterations >= 1,
            f"max_iterations must be an integer >= 1, got {self.max_iterations!r}",
        )
        require(self.line_search_max >= 1, f"line_search_max must be >= 1, got {self.line_search_max!r}")
        require(
            self.line_search_rule in LINE_SEARCH_RULES,
            f"line_search_rule must be one of {LINE_SEARCH_RULES}, got {self.line_search_rule!r}",
        )
        if self.acceptable_residual is not None:
            require(
                np.isfinite(self.acceptable_residual) and self.acceptable_residual >= self.residual_tolerance,
                f"acceptable_residual must be None or finite and >= residual_tolerance "
                f"({self.residual_tolerance!r}), got {self.acceptable_residual!r}",
            )
        require(
            isinstance(self.stall_iterations, int) and self.stall_iterations >= 1,
            f"stall_iterations must be an integer >= 1, got {self.stall_iterations!r}",
        )
        require(
            np.isfinite(self.refresh_below) and 0 <= self.refresh_below <= 1,
            f"refresh_below must be in [0, 1], got {self.refresh_below!r}",
        )
        require(
            np.isfinite(self.floor_acceptance_cap) and self.floor_acceptance_cap >= self.residual_tolerance,
            f"floor_acceptance_cap must be finite and >= residual_tolerance ({self.residual_tolerance!r}), "
            f"got {self.floor_acceptance_cap!r}",
        )
        require(
            np.isfinite(self.floor_correction) and self.floor_correction > 0,
            f"floor_correction must be finite and > 0, got {self.floor_correction!r}",
        )
        require(self.criterion in CRITERIA, f"criterion must be one of {CRITERIA}, got {self.criterion!r}")
        require(self.predictor in PREDICTORS, f"predictor must be one of {PREDICTORS}, got {self.predictor!r}")
        require(
            self.residual_norm in RESIDUAL_NORMS,
            f"residual_norm must be one of {RESIDUAL_NORMS}, got {self.residual_norm!r}",
        )


@dataclass(frozen=True)
class Stepping:
    """Load stepping.

    The solve visits the milestones load_factors (default: i / n_steps, i = 1..n_steps) in order and
    never steps across one. A failed step is retried with increment * cut_factor down to the smallest
    increment (``smallest_increment``: min_increment, or max_cuts cuts of the largest milestone spacing);
    after a step converged with at most easy_iterations corrections (not one accepted at the noise floor)
    the increment grows by grow_factor up to max_increment (default: the largest milestone spacing).
    target_dF: the largest entry of F - F_committed a step should ask of any Gauss point; after each step
    the next increment is at most target_dF / c, c = max_g |dF_g| / |increment| the strain concentration
    the step just showed (never below the smallest increment). For materials whose cost or whose Newton
    convergence follows the increment of the worst point (a DEM REV: measured on the rough-platen case,
    points next to the pressure side take 3-4.6 times the axial increment, and a step that asks them for
    more than a few 1e-3 stalls). None (default): no such limit.
    """

    n_steps: int = 10
    """[steps] The equal milestones of the load factor (from [loading] in a case file)."""
    load_factors: tuple[float, ...] | None = None
    """[- (load factor)] The milestones the solve visits and never steps across; unset: i / n_steps."""
    min_increment: float | None = None
    """[- (load factor)] The smallest increment a cut may leave: a step failing where the next cut would go
    below it stops the run. Unset: from max_cuts, else DEFAULT_MIN_INCREMENT."""
    max_cuts: int | None = None
    """[cuts] How deep a step may be cut, relative to the load steps: the smallest increment is the largest
    milestone spacing x cut_factor^max_cuts, the same depth whatever n_steps. Unset: min_increment decides."""
    max_increment: float | None = None
    """[- (load factor)] The largest increment growth may reach; unset: the largest milestone spacing."""
    cut_factor: float = 0.5
    """[-] A failed step is retried with its increment times this."""
    grow_factor: float = 1.5
    """[-] After an easy step the increment grows by this factor."""
    easy_iterations: int = 4
    """[iterations] A step converged in at most this many corrections (not at the noise floor) is easy."""
    target_dF: float | None = None
    """[- (entry of F)] The largest entry of F - F_committed a step should ask of any Gauss point: the next
    increment is scaled by the strain concentration the last step showed. Unset: no such limit."""

    def __post_init__(self):
        require(
            isinstance(self.n_steps, int) and self.n_steps >= 1,
            f"n_steps must be an integer >= 1, got {self.n_steps!r}",
        )
        if self.load_factors is not None:
            factors = tuple(float(v) for v in self.load_factors)
            require(len(factors) >= 1 and all(np.isfinite(factors)), f"load_factors must be finite, got {factors}")
            require(
                all(a != b for a, b in pairwise(factors)),
                f"consecutive load_factors must differ, got {factors}",
            )
            object.__setattr__(self, "load_factors", factors)
        if self.min_increment is not None:
            require(0 < self.min_increment, f"min_increment must be > 0, got {self.min_increment!r}")
        if self.max_cuts is not None:
            require(
                isinstance(self.max_cuts, int) and not isinstance(self.max_cuts, bool) and 0 <= self.max_cuts <= 30,
                f"max_cuts must be an integer in [0, 30], got {self.max_cuts!r}",
            )
            require(
                self.min_increment is None,
                f"min_increment ({self.min_increment!r}) and max_cuts ({self.max_cuts!r}) both bound the cuts: "
                "expected one of them",
            )
        require(0 < self.cut_factor < 1, f"cut_factor must lie in (0, 1), got {self.cut_factor!r}")
        if self.max_increment is not None:
            require(
                self.max_increment >= self.smallest_increment,
                f"max_increment must be >= the smallest increment {self.smallest_increment:g}, "
                f"got {self.max_increment!r}",
            )
        require(self.grow_factor >= 1, f"grow_factor must be >= 1, got {self.grow_factor!r}")
        require(self.easy_iterations >= 0, f"easy_iterations must be >= 0, got {self.easy_iterations!r}")
        if self.target_dF is not None:
            require(
                np.isfinite(self.target_dF) and self.target_dF > 0,
                f"target_dF must be None or finite and > 0, got {self.target_dF!r}",
            )

    @property
    def milestones(self) -> tuple[float, ...]:
        if self.load_factors is not None:
            return self.load_factors
        return tuple(i / self.n_steps for i in range(1, self.n_steps + 1))

    @property
    def spacing(self) -> float:
        """The largest distance between consecutive milestones (from 0)."""
        return max(abs(b - a) for a, b in pairwise((0.0, *self.milestones)))

    @property
    def smallest_increment(self) -> float:
        """The smallest increment a cut may leave: min_increment, or max_cuts cuts of the spacing."""
        if self.min_increment is not None:
            return float(self.min_increment)
        if self.max_cuts is not None:
            return self.spacing * self.cut_factor**self.max_cuts
        return DEFAULT_MIN_INCREMENT

    @property
    def largest_increment(self) -> float:
        if self.max_increment is not None:
            return float(self.max_increment)
        return max(self.spacing, self.smallest_increment)
