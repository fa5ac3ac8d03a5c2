"""Declarative, validated configuration of one REV: :class:`RevSpec` and :class:`QuasiStatic`.

The defaults are the paper's micro model (Nitka et al. 2011, section 3; DESIGN.md "The micro model").
Units are whatever the caller uses, consistently; 2D quantities are per unit out-of-plane length:
``sigma0`` is a force per length, ``k_n = kappa * sigma0`` a force per length per overlap.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from yade_rev.errors import SpecError

#: Effects a REV may ask for; the scene's engine list holds only what they need (DESIGN.md).
KNOWN_EFFECTS = ("friction", "normal_damping", "rolling_resistance", "cohesion")
#: Bumped whenever the preparation procedure changes: it is part of every cache key.
PREPARATION_VERSION = 1
#: The DEM engines a REV may run on: YADE, or the native NumPy DEM (yade_rev.native, a cross-check of YADE's).
ENGINES = ("yade", "native")


def _positive(name: str, value: Any, *, integer: bool = False) -> None:
    kind = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kind) or not math.isfinite(value) or value <= 0:
        expected = "a positive int" if integer else "a positive finite number"
        raise SpecError(f"{name} = {value!r}: expected {expected}")


def _non_negative(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise SpecError(f"{name} = {value!r}: expected a finite number >= 0")


@dataclass(frozen=True)
class QuasiStatic:
    """How one increment of the deformation gradient is applied: the accuracy-vs-time knobs.

    The increment ``dF_rel = F_new F_old^-1`` is imposed over ``n_steps(dF_rel)`` DEM steps at a constant
    velocity gradient, then the sample relaxes (velGrad = 0) until the unbalanced-force ratio
    (``utils.unbalancedForce()``) is below ``relax_tolerance``, but for at least ``min_relax_steps`` and at
    most ``max_relax_steps`` steps. ``max_relax_steps = 0`` (with ``min_relax_steps = 0``): no relaxation,
    the increment's loading only, as the direct DEM and YADE's own FEMxDEM load.

    The strain measure of an increment is ``max |dF_rel - I|`` (largest absolute entry), so that
    ``steps_per_strain = 1e6`` applies an axial increment of 1e-4 in 100 steps and 1e-3 in 1000
    (YADE-NOTES' table: 0.1 % and 0.5 % of the stress increment from the slow reference with 100
    relaxation steps). ``relax_tolerance = 1e-3``: with ``min_relax_steps = 100`` the 400-disc sample
    is below it after loading at that rate, so the table's 100-relaxation-step accuracy is what the
    defaults give; a tighter tolerance mostly adds steps (the remaining error is path dependent).
    """

    steps_per_strain: float = 1.0e6
    """[DEM steps per unit strain] The loading rate: an increment of strain measure s takes s x this many steps."""
    min_steps: int = 100
    """[DEM steps] The fewest steps an increment is applied over (also the window of a drift measurement)."""
    max_steps: int = 200_000
    """[DEM steps] The most steps an increment is applied over."""
    relax_tolerance: float = 1e-3
    """[-] The relaxation after an increment stops once the unbalanced-force ratio is below this."""
    min_relax_steps: int = 100
    """[DEM steps] The fewest relaxation steps after an increment."""
    max_relax_steps: int = 20_000
    """[DEM steps] The most relaxation steps after an increment; 0 (with min_relax_steps = 0): no relaxation."""

    def __post_init__(self) -> None:
        _positive("QuasiStatic.steps_per_strain", self.steps_per_strain)
        _positive("QuasiStatic.min_steps", self.min_steps, integer=True)
        _positive("QuasiStatic.max_steps", self.max_steps, integer=True)
        _positive("QuasiStatic.relax_tolerance", self.relax_tolerance)
        for name in ("min_relax_steps", "max_relax_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise SpecError(f"QuasiStatic.{name} = {value!r}: expected an int >= 0")
        if self.max_steps < self.min_steps:
            raise SpecError(f"QuasiStatic.max_steps = {self.max_steps}: expected >= min_steps = {self.min_steps}")
        if self.max_relax_steps < self.min_relax_steps:
            raise SpecError(
                f"QuasiStatic.max_relax_steps = {self.max_relax_steps}: expected >= "
                f"min_relax_steps = {self.min_relax_steps}"
            )

    @staticmethod
    def strain(dF_rel: np.ndarray) -> float:
        """The strain measure of a relative increment: the largest absolute entry of ``dF_rel - I``."""
        d = np.asarray(dF_rel, dtype=float)
        return float(np.max(np.abs(d - np.eye(d.shape[-1]))))

    @property
    def relaxes(self) -> bool:
        """Whether an increment is followed by a relaxation (``max_relax_steps > 0``)."""
        return self.max_relax_steps > 0

    def loading_only(self) -> QuasiStatic:
        """These settings without the relaxation (the shipped cases' protocol)."""
        return dataclasses.replace(self, min_relax_steps=0, max_relax_steps=0)

    def relaxed(self) -> QuasiStatic:
        """These settings with the default relaxation (``QuasiStatic()``'s relaxation fields)."""
        default = QuasiStatic()
        return dataclasses.replace(
            self,
            min_relax_steps=default.min_relax_steps,
            max_relax_steps=default.max_relax_steps,
            relax_tolerance=default.relax_tolerance,
        )

    def n_steps(self, dF_rel: np.ndarray) -> int:
        """DEM steps over which ``dF_rel`` is imposed: steps_per_strain * strain, clipped to [min, max]."""
        n = math.ceil(self.steps_per_strain * self.strain(dF_rel) - 1e-9)  # 1 - (1 - 1e-3) is not 1e-3
        return int(min(max(n, self.min_steps), self.max_steps))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> QuasiStatic:
        return cls(**data)


@dataclass(frozen=True)
class RevSpec:
    """One periodic 2D granular REV: discs in a periodic cell, the contact model, the preparation.

    - ``n_discs`` discs with diameters uniform in ``[diameter_ratio * diameter, diameter]``
      (``diameter`` = a, the largest).
    - Consolidated isotropically (frictionless, then friction on and relaxed) to the 2D pressure
      ``sigma0`` (force per length, > 0 meaning compression), within ``pressure_tolerance`` (relative,
      every component of the stress tensor, shear included).
    - Contacts: linear normal ``f_n = k_n delta`` with ``k_n = kappa * sigma0``; tangential ``k_t =
      kt_kn * k_n`` with Coulomb ``|f_t| <= friction * f_n`` (effect "friction"); a normal viscous force
      at ``damping_ratio`` of critical for the two-disc oscillation (effect "normal_damping").
      Optional effects: "rolling_resistance" (``rolling_stiffness`` = YADE's alphaKr, ``rolling_friction``
      = etaRoll) and "cohesion" (``cohesion`` = YADE's normalCohesion = shearCohesion, a stress whose
      bond strength is ``cohesion * min(R1, R2)**2``); both use YADE's CohFrictMat law, which has no
      viscous damping, so they exclude "normal_damping" (use ``numerical_damping`` instead).
    - Disc masses are 2D: ``density * pi r^2`` per unit length (inertia ``m r^2 / 2``).
    - ``dt = timestep_safety * 2 sqrt(m_min / k_n)`` (a fraction of the critical step of the lightest disc
      on one contact).
    - ``numerical_damping``: YADE's non-viscous NewtonIntegrator damping during loading (0: none).
    - ``engine``: "yade" (default) or "native" (yade_rev.native: the same micro model in NumPy, started
      from YADE's prepared sample; "friction" and "normal_damping" only, no numerical damping). The
      default is left out of ``to_dict()`` and ``key()``, so specs and caches from before it are the same.
    """

    n_discs: int = 400
    """[discs] Discs in the periodic cell (at least 4)."""
    diameter: float = 1.0e-3
    """[length units of the case] The largest disc diameter a."""
    diameter_ratio: float = 0.5
    """[-] The smallest diameter over the largest: diameters are uniform in [diameter_ratio * a, a]."""
    sigma0: float = 1.0e5
    """[stress units of the case] The isotropic pressure the sample is consolidated to (2D: force per
    length, compression positive); the unit of the case's pressures."""
    kappa: float = 1000.0
    """[-] The contact stiffness level: normal stiffness k_n = kappa * sigma0."""
    kt_kn: float = 1.0
    """[-] Tangential over normal contact stiffness, k_t / k_n."""
    friction: float = 0.5
    """[-] Coulomb's coefficient of the contacts, |f_t| <= friction * f_n (effect "friction")."""
    damping_ratio: float = 1.0
    """[-] The normal viscous force as a fraction of critical for the two-disc oscillation (effect
    "normal_damping")."""
    density: float = 2600.0
    """[mass per volume] The discs' density (2D masses: density * pi r^2 per unit length)."""
    effects: tuple[str, ...] = ("friction", "normal_damping")
    """The contact effects: friction, normal_damping, rolling_resistance, cohesion (the last two exclude
    normal_damping)."""
    rolling_stiffness: float = 0.0
    """[-] YADE's alphaKr, the rolling stiffness (effect "rolling_resistance")."""
    rolling_friction: float = 0.0
    """[-] YADE's etaRoll, the rolling friction (effect "rolling_resistance")."""
    cohesion: float = 0.0
    """[stress units of the case] YADE's normalCohesion = shearCohesion; a bond holds cohesion * min(R1, R2)^2
    (effect "cohesion")."""
    numerical_damping: float = 0.0
    """[-] YADE's non-viscous NewtonIntegrator damping during loading, in [0, 1) (0: none)."""
    seed: int = 0
    """The random seed of the sample's disc sizes and positions."""
    timestep_safety: float = 0.1
    """[-] The DEM time step as a fraction of the lightest disc's critical step on one contact, in (0, 0.5]."""
    pressure_tolerance: float = 5e-3
    """[-] The consolidation stops when every stress component is within this fraction of sigma0."""
    quasi_static: QuasiStatic = field(default_factory=QuasiStatic)
    """How each increment of F is applied: the table [rev.quasi_static]."""
    engine: str = "yade"
    """The DEM engine: yade, or native (the same micro model in NumPy, from YADE's prepared sample; effects
    friction and normal_damping only, no numerical damping)."""

    def __post_init__(self) -> None:
        _positive("RevSpec.n_discs", self.n_discs, integer=True)
        if self.n_discs < 4:
            raise SpecError(f"RevSpec.n_discs = {self.n_discs}: expected at least 4 discs")
        for name in ("diameter", "sigma0", "kappa", "kt_kn", "density"):
            _positive(f"RevSpec.{name}", getattr(self, name))
        if not (0 < self.diameter_ratio <= 1):
            raise SpecError(f"RevSpec.diameter_ratio = {self.diameter_ratio!r}: expected a number in (0, 1]")
        for name in ("friction", "damping_ratio", "rolling_stiffness", "rolling_friction", "cohesion"):
            _non_negative(f"RevSpec.{name}", getattr(self, name))
        if not (0 <= self.numerical_damping < 1):
            raise SpecError(f"RevSpec.numerical_damping = {self.numerical_damping!r}: expected in [0, 1)")
        if not (0 < self.timestep_safety <= 0.5):
            raise SpecError(f"RevSpec.timestep_safety = {self.timestep_safety!r}: expected in (0, 0.5]")
        if not (0 < self.pressure_tolerance <= 0.05):
            raise SpecError(f"RevSpec.pressure_tolerance = {self.pressure_tolerance!r}: expected in (0, 0.05]")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SpecError(f"RevSpec.seed = {self.seed!r}: expected an int >= 0")
        if isinstance(self.effects, str) or not isinstance(self.effects, tuple | list):
            raise SpecError(f"RevSpec.effects = {self.effects!r}: expected a tuple of names from {KNOWN_EFFECTS}")
        unknown = [e for e in self.effects if e not in KNOWN_EFFECTS]
        if unknown:
            raise SpecError(f"RevSpec.effects: unknown effect(s) {unknown!r}: expected names from {KNOWN_EFFECTS}")
        if len(set(self.effects)) != len(self.effects):
            raise SpecError(f"RevSpec.effects = {self.effects!r}: expected each effect once")
        # Canonical order: the same set gives the same key and the same engines.
        object.__setattr__(self, "effects", tuple(e for e in KNOWN_EFFECTS if e in self.effects))
        if self.uses_cohfrict and "normal_damping" in self.effects:
            raise SpecError(
                f"RevSpec.effects = {self.effects!r}: 'normal_damping' cannot be combined with "
                "'rolling_resistance' or 'cohesion' (YADE 2023.02a's CohFrictMat law has no viscous "
                "damping): expected one of the two groups; use numerical_damping with the second"
            )
        if not isinstance(self.quasi_static, QuasiStatic):
            raise SpecError(f"RevSpec.quasi_static = {self.quasi_static!r}: expected a QuasiStatic")
        if self.engine not in ENGINES:
            raise SpecError(f"RevSpec.engine = {self.engine!r}: expected one of {ENGINES}")
        if self.engine == "native" and (self.uses_cohfrict or self.numerical_damping):
            raise SpecError(
                f"RevSpec.engine = 'native' with effects {self.effects!r} and numerical_damping = "
                f"{self.numerical_damping!r}: expected only 'friction' / 'normal_damping' and no numerical damping"
            )

    # -- derived quantities -------------------------------------------------------------------------
    @property
    def uses_cohfrict(self) -> bool:
        return "rolling_resistance" in self.effects or "cohesion" in self.effects

    @property
    def k_n(self) -> float:
        """Normal contact stiffness kappa * sigma0 (force per length per overlap)."""
        return self.kappa * self.sigma0

    @property
    def k_t(self) -> float:
        return self.kt_kn * self.k_n

    @property
    def mu(self) -> float:
        """The Coulomb coefficient in effect (0 when "friction" is not among the effects)."""
        return self.friction if "friction" in self.effects else 0.0

    @property
    def radius_range(self) -> tuple[float, float]:
        return 0.5 * self.diameter * self.diameter_ratio, 0.5 * self.diameter

    @property
    def timestep(self) -> float:
        m_min = self.density * math.pi * self.radius_range[0] ** 2
        return self.timestep_safety * 2.0 * math.sqrt(m_min / self.k_n)

    @property
    def cell_depth(self) -> float:
        """The out-of-plane size of the cell (4 a: PeriTriaxController-style minimum sizes stay valid)."""
        return 4.0 * self.diameter

    # -- identity --------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["effects"] = list(self.effects)
        if self.engine == "yade":  # the default leaves the dict (and the cache key) as before the field
            del data["engine"]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RevSpec:
        data = dict(data)
        if "effects" in data:
            data["effects"] = tuple(data["effects"])
        if isinstance(data.get("quasi_static"), dict):
            data["quasi_static"] = QuasiStatic.from_dict(data["quasi_static"])
        return cls(**data)

    def key(self) -> str:
        """Stable hash of everything that affects the prepared sample (the cache key).

        The quasi-static settings of later increments do not change the sample and are left out.
        """
        data = self.to_dict()
        data.pop("quasi_static")
        data["preparation_version"] = PREPARATION_VERSION
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:20]
