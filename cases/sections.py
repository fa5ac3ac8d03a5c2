"""The case format's own sections: mesh, boundary conditions, loading, output, direct, material,
regularisation (the DEM material's tangent and pool: cases.dem_sections).

Each is a frozen dataclass checked in ``__post_init__`` (one-line :class:`CaseError`). The REV and
solver sections are the other packages' own classes (``yade_rev.RevSpec``, ``fem.solver.NewtonSettings``
and ``Stepping``), built in :mod:`cases.config`.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass

from cases.errors import CaseError
from cases.schema import one_of, positive

COMPONENTS = {"x": 0, "y": 1}
BOUNDARY_KINDS = ("fix", "platen", "pressure", "isochoric", "periodic")
RECT_SETS = ("left", "right", "bottom", "top", "bottom-left", "bottom-right", "top-left", "top-right")
# The outward normal component of the rectangle's named sides: where a pressure acts.
NORMAL_COMPONENT = {"left": "x", "right": "x", "bottom": "y", "top": "y"}
ELEMENTS = ("Q8", "Q9", "Q4", "T6", "T3")
DIRECT_PATHS = ("oedometer", "drained", "undrained", "none")
MATERIALS = ("dem", "elastic")
LOADING_KINDS = ("footing", "wall")  # boundary-value problems; unset: an element test
SHEAR_CONTROLS = ("stress", "strain")  # yade_rev.direct.SHEAR_CONTROLS, without loading YADE
REGULARISATIONS = ("none", "second-gradient")  # fem.second_gradient.KINDS


@dataclass(frozen=True)
class MeshConfig:
    """A structured rectangle (the paper's 4 Q8 elements by default) or a gmsh file."""

    width: float = 1.0
    """[length units of the case] The rectangle's extent in x (the REV's sizes do not depend on it)."""
    height: float = 1.0
    """[length units of the case] The rectangle's extent in y, H0: the platen moves by axial_strain * H0."""
    nx: int = 2
    """[elements] Elements of the rectangle along x."""
    ny: int = 2
    """[elements] Elements of the rectangle along y."""
    element: str = "Q8"
    """The rectangle's element: Q8 (serendipity, 2 x 2 Gauss points), Q9 (Lagrange, 3 x 3), Q4 (2 x 2), or
    each cell cut into two triangles: T6 (three points each) or T3 (one)."""
    file: str | None = None
    """A gmsh .msh file instead of the rectangle (a relative path: next to the case file, else from the
    working folder): its physical groups name the boundary sets; width, height, nx, ny, element unused."""

    def __post_init__(self) -> None:
        for name in ("width", "height", "nx", "ny"):
            positive(getattr(self, name), f"mesh.{name}")
        one_of(self.element, ELEMENTS, "mesh.element")


@dataclass(frozen=True)
class BoundaryConfig:
    """One condition on a named set: exactly one of fix, platen, pressure, isochoric, periodic
    (periodic may carry isochoric or pressure: what sets the stretch of the periodic pair)."""

    set: str
    """The node/edge set the condition acts on: left, right, bottom, top or a corner (bottom-left, ...) of the
    rectangle, or a physical group of the mesh file."""
    fix: str | None = None
    """Components held at 0: "x", "y" (sliding) or "xy" (blocked)."""
    platen: str | None = None
    """The loaded component ("x" or "y"): u = -loading.axial_strain * H0 * lambda, lambda the load factor
    from 0 to 1. Exactly one platen per case."""
    pressure: float | None = None
    """[x rev.sigma0] A follower pressure on the set (its outward normal); with periodic, the mean stress
    that acts on both sides of the pair."""
    isochoric: str | None = None
    """The component ("x" or "y", normal to the platen's) moved so that the specimen's area stays A0 (the
    undrained test); with periodic, the pair is stretched apart instead."""
    periodic: str | None = None
    """The opposite set: u(set) - u(periodic) = 0 at equal coordinate along the side (periodic sides),
    plus the stretch that isochoric or pressure sets."""

    def __post_init__(self) -> None:
        given = [k for k in BOUNDARY_KINDS if getattr(self, k) is not None]
        if len(given) != 1 and set(given) not in ({"isochoric", "periodic"}, {"pressure", "periodic"}):
            raise CaseError(
                f"boundary on set {self.set!r}: give exactly one of {', '.join(BOUNDARY_KINDS)} "
                f"(or periodic with isochoric or pressure), got {', '.join(given) or 'none'}"
            )
        if self.periodic is not None and self.periodic == self.set:
            raise CaseError(f"boundary {self.set}.periodic = {self.periodic!r}: expected the opposite set")
        if self.fix is not None and (
            not self.fix or set(self.fix) - set(COMPONENTS) or len(set(self.fix)) < len(self.fix)
        ):
            raise CaseError(f"boundary {self.set}.fix = {self.fix!r}: expected 'x', 'y' or 'xy'")
        for key in ("platen", "isochoric"):
            value = getattr(self, key)
            if value is not None and value not in COMPONENTS:
                raise CaseError(f"boundary {self.set}.{key} = {value!r}: expected 'x' or 'y'")
        if self.pressure is not None:
            positive(self.pressure, f"boundary {self.set}.pressure", strict=False)

    @property
    def kind(self) -> str:
        """The condition's kind ("periodic" also when it carries isochoric or pressure)."""
        if self.periodic is not None:
            return "periodic"
        return next(k for k in BOUNDARY_KINDS if getattr(self, k) is not None)

    def components(self) -> tuple[str, ...]:
        """The displacement components this condition prescribes ('' for a pressure)."""
        if self.periodic is not None:
            return ("x", "y")  # relative to the opposite set, both components
        return tuple(self.fix or self.platen or self.isochoric or "")


@dataclass(frozen=True)
class LoadingConfig:
    """The loading programme: platen displacement -axial_strain * H0 reached in n_steps (an element test), or,
    for a boundary-value problem (kind footing or wall), the platen set's displacement, the length that
    scales it and the set whose pressure is the surcharge q0 (the figure: mean platen pressure / q0 against
    displacement / reference_length)."""

    axial_strain: float = 0.03
    """[-] The platen's final displacement over H0 (compression positive), in (0, 0.5); unused when
    displacement is given."""
    n_steps: int = 30
    """[steps] Load steps the solver aims at (equal milestones of the load factor; cut and grown steps
    come on top, see [solver.stepping])."""
    kind: str | None = None
    """What the case loads and draws: unset, an element test (figures by direct.path, x axis eps_a); footing
    (load-settlement beside Prandtl's q0 N_q) or wall (wall pressure beside Rankine's K_p q0)."""
    displacement: float | None = None
    """[length units of the case] The platen set's final displacement in its component, signed (a footing
    pushed down: negative y; a wall at x = 0 pushed into the soil: positive x); footing and wall only."""
    reference_length: float | None = None
    """[length units of the case] The length the figure's displacement is divided by: the footing's width B
    (both halves, on a half domain), the wall's height H; footing and wall only."""
    surcharge: str | None = None
    """The set whose [[boundary]] pressure is the surcharge q0 (the figure's pressure is divided by it);
    footing and wall only."""

    def __post_init__(self) -> None:
        if not 0 < self.axial_strain < 0.5:
            raise CaseError(f"loading.axial_strain = {self.axial_strain!r}: expected a number in (0, 0.5)")
        positive(self.n_steps, "loading.n_steps")
        if self.kind is None:
            extra = [k for k in ("displacement", "reference_length", "surcharge") if getattr(self, k) is not None]
            if extra:
                raise CaseError(f"loading.{extra[0]} needs loading.kind = one of {', '.join(LOADING_KINDS)}")
            return
        one_of(self.kind, LOADING_KINDS, "loading.kind")
        for key in ("displacement", "reference_length", "surcharge"):
            if getattr(self, key) is None:
                raise CaseError(f"loading.kind = {self.kind!r} needs loading.{key}")
        if not self.displacement:
            raise CaseError(f"loading.displacement = {self.displacement!r}: expected a signed, non-zero length")
        positive(self.reference_length, "loading.reference_length")

    def platen_displacement(self, extent: float) -> float:
        """The platen's final displacement in its component: ``displacement``, else -axial_strain * extent
        (extent: the mesh's in that component, H0)."""
        return self.displacement if self.displacement is not None else -self.axial_strain * extent


@dataclass(frozen=True)
class SelectiveConfig:
    """The selective two-scale (coupling.selective): a Gauss point whose response is linear rests, its stress
    predicted from its last tangent without a REV run, until its indicator or a verification wakes it."""

    enabled: bool = False
    """Let Gauss points rest; false: every REV runs on every iterate (the results are those without it)."""
    tolerance: float = 0.02
    """[- (fraction of |P|)] The largest relative stress error of a resting point's prediction: a verified point
    off by more wakes with its neighbours and the iterate is evaluated again with them; a step forecast within
    half of it may put a point to rest."""
    verify_fraction: float = 0.25
    """[- (fraction of the resting points)] The resting points verified by a real REV run each step, in rotation."""

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise CaseError(f"selective.enabled = {self.enabled!r}: expected true or false")
        _fraction(self.tolerance, "selective.tolerance", 1.0 - 1e-12)
        _fraction(self.verify_fraction, "selective.verify_fraction", 1.0)


def _fraction(value, where: str, largest: float) -> None:
    """A number in (0, largest] (largest 1: the interval (0, 1]; just below 1: (0, 1))."""
    if not (isinstance(value, int | float) and not isinstance(value, bool) and 0 < value <= largest):
        raise CaseError(f"{where} = {value!r}: expected a number in (0, 1{']' if largest == 1.0 else ')'}")


@dataclass(frozen=True)
class OutputConfig:
    """Checkpoint interval and the steps whose Gauss-point fields are mapped: ``field_steps`` by step
    number, or ``field_strains`` by axial strain (the converged step nearest each; a run whose steps are
    sized by the Gauss points has no fixed step per strain). Neither: the middle and last steps."""

    checkpoint_every: int = 5
    """[steps] A checkpoint (the REV states and the solver's state, to resume from) every this many converged
    steps."""
    field_steps: tuple[int, ...] = ()
    """[steps] The recorded steps whose Gauss-point fields are mapped (0: the unloaded state)."""
    field_strains: tuple[float, ...] = ()
    """[- (axial strain)] The axial strains whose fields are mapped, each at the converged step nearest to it."""

    def __post_init__(self) -> None:
        positive(self.checkpoint_every, "output.checkpoint_every")
        for i, s in enumerate(self.field_steps):
            positive(s, f"output.field_steps[{i}]", strict=False)
        for i, s in enumerate(self.field_strains):
            positive(s, f"output.field_strains[{i}]")
        if self.field_steps and self.field_strains:
            raise CaseError("output: give field_steps or field_strains, not both")


@dataclass(frozen=True)
class DirectConfig:
    """The direct-DEM reference: the same path on one REV in YADE alone."""

    path: str = "none"
    """The element test run on one REV to the case's axial strain: oedometer, drained (constant lateral
    stress), undrained (constant area), or none."""
    n_records: int = 30
    """[records] Stress states recorded along the path at equal strain increments, besides the consolidated one."""
    lateral_stress: float = 1.0
    """[x rev.sigma0] The lateral stress held on the drained path."""
    shear: str = "stress"
    """stress: sigma_xy held at 0, as on the specimen's shear-free boundaries; strain: F_xy = 0."""
    relax: bool = False
    """True: relaxed before each record, the twin of a run whose REVs relax after every step (yade_rev.direct);
    False: loaded continuously, as the paper's direct DEM and REVs that do not relax (the shipped cases)."""
    axial_strain: float | None = None
    """[-] The path's final axial strain; unset: loading.axial_strain (a footing or wall case sets it: its
    loading is a displacement, and the friction angles need the path past its peak)."""

    def __post_init__(self) -> None:
        one_of(self.path, DIRECT_PATHS, "direct.path")
        one_of(self.shear, SHEAR_CONTROLS, "direct.shear")
        positive(self.n_records, "direct.n_records")
        positive(self.lateral_stress, "direct.lateral_stress")
        if self.axial_strain is not None and not 0 < self.axial_strain < 0.5:
            raise CaseError(f"direct.axial_strain = {self.axial_strain!r}: expected a number in (0, 0.5)")


@dataclass(frozen=True)
class MaterialConfig:
    """The material at the Gauss points: the REVs (dem), or a check of the mesh and its boundary conditions
    in a second (elastic: fem's Neo-Hookean law carrying the consolidated stress, no YADE, no direct DEM)."""

    kind: str = "dem"
    """dem: one YADE REV per Gauss point (the FEM x DEM); elastic: fem.materials.NeoHookean prestressed by
    the REV's consolidated stress -rev.sigma0 I, with the moduli below."""
    bulk_modulus: float | None = None
    """[x rev.sigma0] The elastic check's plane bulk modulus K; unset: the Voigt estimate of a disc packing,
    K = z phi kappa / (2 pi) with coordination z = 4 and solid fraction phi = 0.8 (cases.elastic)."""
    shear_modulus: float | None = None
    """[x rev.sigma0] The elastic check's shear modulus G; unset: the Voigt estimate
    G = z phi kappa (1 + kt_kn) / (4 pi)."""

    def __post_init__(self) -> None:
        one_of(self.kind, MATERIALS, "material.kind")
        for name in ("bulk_modulus", "shear_modulus"):
            if getattr(self, name) is not None:
                positive(getattr(self, name), f"material.{name}")


@dataclass(frozen=True)
class RegularisationConfig:
    """The continuum's internal length: none (the plain element) or a local second-gradient model
    (fem.second_gradient)."""

    kind: str = "none"
    """none: the plain element (a band past the peak follows the mesh); second-gradient: a micro-gradient on the
    corner nodes tied weakly to Grad u, with an elastic double stress of modulus D (quadratic elements only)."""
    modulus: float = 0.0
    """[x rev.sigma0 x (length units of the case)^2] D / sigma0 of the second-gradient law: for a softening
    modulus H (stress per unit strain) the internal length is l = sqrt(D / |H|), a band about 2 pi l wide.
    Needed (> 0) by second-gradient, ignored by none."""
    penalty: float = 0.0
    """[x rev.sigma0] rho of the augmented link, rho/2 |Grad u - v|^2 at every Gauss point (it vanishes where
    v = Grad u): it keeps the Gauss points of a softening element from splitting, one loading and one
    unloading; a few times |H| suffices. 0: the multipliers alone, which tie each element's mean only."""

    def __post_init__(self) -> None:
        one_of(self.kind, REGULARISATIONS, "regularisation.kind")
        for name in ("modulus", "penalty"):
            if not math.isfinite(getattr(self, name)):
                raise CaseError(f"regularisation.{name} = {getattr(self, name)!r}: expected a finite number")
        positive(self.penalty, "regularisation.penalty", strict=False)
        if self.kind == "second-gradient":
            positive(self.modulus, "regularisation.modulus")
        else:
            positive(self.modulus, "regularisation.modulus", strict=False)


def check_boundaries(boundary: tuple[BoundaryConfig, ...], available_sets: typing.Iterable[str]) -> None:
    """Consistency of the boundary conditions (sets exist, no DOF both loaded and prescribed)."""
    available = set(available_sets)
    known = ", ".join(sorted(available))
    seen: dict[tuple[str, str], str] = {}
    for bc in boundary:
        if bc.set not in available:
            raise CaseError(f"boundary set {bc.set!r} is not in the mesh: expected one of {known}")
        if bc.periodic is not None and bc.periodic not in available:
            raise CaseError(f"boundary {bc.set}.periodic = {bc.periodic!r} is not in the mesh: expected one of {known}")
        if bc.periodic is not None and any(other.set == bc.periodic for other in boundary):
            raise CaseError(
                f"boundary set {bc.periodic!r} is the source of the periodic pair on {bc.set!r}: "
                "expected no other condition on it (give it on the pair)"
            )
        comps = NORMAL_COMPONENT.get(bc.set, "xy") if bc.kind == "pressure" else bc.components()
        for comp in comps:
            if (bc.set, comp) in seen:
                raise CaseError(
                    f"boundary set {bc.set!r} component {comp}: both {seen[(bc.set, comp)]} and {bc.kind} given; "
                    "expected one condition per set and component"
                )
            seen[(bc.set, comp)] = bc.kind
    _check_platen(boundary)


def _check_platen(boundary: tuple[BoundaryConfig, ...]) -> None:
    platens = [b for b in boundary if b.platen is not None]
    if len(platens) != 1:
        raise CaseError(f"[[boundary]]: expected exactly one platen (the loaded face), got {len(platens)}")
    iso = [b for b in boundary if b.isochoric is not None]
    if len(iso) > 1:
        raise CaseError(f"[[boundary]]: expected at most one isochoric face, got {len(iso)}")
    if iso and iso[0].isochoric == platens[0].platen:
        raise CaseError(
            f"boundary {iso[0].set}.isochoric = {iso[0].isochoric!r}: expected the component normal to the "
            f"platen's ({platens[0].platen!r})"
        )
