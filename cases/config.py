"""Case files: a small, validated TOML format, one file per test.

A case is read with :mod:`tomllib`, merged with an optional preset (``[presets.NAME]``, a table
of dotted overrides) and with command-line overrides (``--set rev.n_discs=100``), then checked
section by section into frozen dataclasses.  Every problem raises :class:`CaseError` with one
line naming the key, the value and what was expected.

Sections (see ``cases/*.toml`` for complete examples)::

    name, description, title        strings
    [mesh]      width, height, nx, ny, element  (a structured rectangle)  or  file (gmsh path)
    [[boundary]] one table per condition on a named node/edge set:
                set = "bottom", fix = "y"          u_y = 0 (sliding; fix = "xy" blocks both)
                set = "top", platen = "y"          u_y = -loading.axial_strain * H0 * lambda
                set = "left", pressure = 1.0       follower pressure, in units of rev.sigma0
                set = "left", isochoric = "x"      u_x chosen so that the area stays A0
                set = "right", periodic = "left"   u(right) - u(left) = 0 at equal y (periodic sides);
                                                   with isochoric = "x": stretched so that the area stays A0;
                                                   with pressure = r: a free stretch, r * sigma0 on both sides
                set = "bottom-left", fix = "x"     corner sets of the rectangle pin a rigid-body mode
    [loading]   axial_strain, n_steps
    [rev]       the fields of yade_rev.RevSpec; [rev.quasi_static] those of QuasiStatic
    [tangent]   kind (forward | central | modified | elastic), delta
    [solver]    Newton settings (the fields of fem.solver.NewtonSettings); [solver.stepping]
                extra fields of fem.solver.Stepping (n_steps comes from [loading])
    [pool]      kind (process | inprocess | mpi, under mpiexec), workers, dedupe, heterogeneous_seeds
    [output]    checkpoint_every, field_steps (steps whose Gauss-point fields are mapped)
    [direct]    path (oedometer | drained | undrained | none), n_records, lateral_stress
    [presets.X] dotted overrides, e.g. "rev.n_discs" = 100
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from cases.errors import CaseError

CASES_DIR = Path(__file__).resolve().parent
COMPONENTS = {"x": 0, "y": 1}
BOUNDARY_KINDS = ("fix", "platen", "pressure", "isochoric", "periodic")
RECT_SETS = ("left", "right", "bottom", "top", "bottom-left", "bottom-right", "top-left", "top-right")
# The outward normal component of the rectangle's named sides: where a pressure acts.
NORMAL_COMPONENT = {"left": "x", "right": "x", "bottom": "y", "top": "y"}
ELEMENTS = ("Q8", "Q9", "Q4")
TANGENTS = ("forward", "central", "modified", "elastic")
POOLS = ("process", "inprocess", "mpi")
DIRECT_PATHS = ("oedometer", "drained", "undrained", "none")
SHEAR_CONTROLS = ("stress", "strain")  # yade_rev.direct.SHEAR_CONTROLS, without loading YADE


# ----------------------------------------------------------------------------------------------
# Generic checking of one table against a dataclass (keys and types)
# ----------------------------------------------------------------------------------------------
def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin in (tuple, list):
        return f"list of {_type_name(typing.get_args(tp)[0])}"
    if tp is type(None):
        return "nothing"
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Return ``value`` checked against type ``tp`` (ints accepted for floats); raise CaseError."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        if value in typing.get_args(tp):
            return value
        raise CaseError(f"{where} = {value!r}: expected one of {_type_name(tp)}")
    if origin in (types.UnionType, typing.Union):
        for option in typing.get_args(tp):
            if option is type(None):
                continue
            try:
                return _coerce(value, option, where)
            except CaseError:
                continue
        raise CaseError(f"{where} = {value!r}: expected {_type_name(tp)}")
    if origin in (tuple, list):
        item = typing.get_args(tp)[0]
        if not isinstance(value, list | tuple):
            raise CaseError(f"{where} = {value!r}: expected a list of {_type_name(item)}")
        items = [_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise CaseError(f"{where} = {value!r}: expected a finite number")
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    else:
        raise TypeError(f"unsupported field type {tp!r} at {where}")
    raise CaseError(f"{where} = {value!r} ({type(value).__name__}): expected {_type_name(tp)}")


def _check_keys(data: dict, allowed: typing.Iterable[str], where: str) -> None:
    allowed = list(allowed)
    for key in data:
        if key not in allowed:
            raise CaseError(f"unknown key {where + '.' if where else ''}{key}: expected one of {', '.join(allowed)}")


def _build(cls: type, data: Any, where: str) -> Any:
    """Build dataclass ``cls`` from table ``data``: unknown keys and wrong types are errors."""
    if not isinstance(data, dict):
        raise CaseError(f"[{where}] must be a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    _check_keys(data, names, where)
    kwargs = {name: _coerce(data[name], hints[name], f"{where}.{name}") for name in names if name in data}
    return cls(**kwargs)


def _positive(value: float | int, where: str, *, strict: bool = True) -> None:
    if (value <= 0) if strict else (value < 0):
        raise CaseError(f"{where} = {value!r}: expected a {'positive' if strict else 'non-negative'} number")


# ----------------------------------------------------------------------------------------------
# Sections
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MeshConfig:
    """A structured rectangle (the paper's 4 Q8 elements by default) or a gmsh file."""

    width: float = 1.0
    height: float = 1.0
    nx: int = 2
    ny: int = 2
    element: str = "Q8"
    file: str | None = None

    def __post_init__(self) -> None:
        _positive(self.width, "mesh.width")
        _positive(self.height, "mesh.height")
        _positive(self.nx, "mesh.nx")
        _positive(self.ny, "mesh.ny")
        if self.element not in ELEMENTS:
            raise CaseError(f"mesh.element = {self.element!r}: expected one of {', '.join(ELEMENTS)}")


@dataclass(frozen=True)
class BoundaryConfig:
    """One condition on a named set: exactly one of fix, platen, pressure, isochoric, periodic
    (periodic may carry isochoric or pressure: what sets the stretch of the periodic pair)."""

    set: str
    fix: str | None = None
    platen: str | None = None
    pressure: float | None = None
    isochoric: str | None = None
    periodic: str | None = None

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
            _positive(self.pressure, f"boundary {self.set}.pressure", strict=False)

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
    """The loading programme: platen displacement -axial_strain * H0 reached in n_steps."""

    axial_strain: float = 0.03
    n_steps: int = 30

    def __post_init__(self) -> None:
        if not 0 < self.axial_strain < 0.5:
            raise CaseError(f"loading.axial_strain = {self.axial_strain!r}: expected a number in (0, 0.5)")
        _positive(self.n_steps, "loading.n_steps")


@dataclass(frozen=True)
class TangentConfig:
    kind: str = "forward"
    delta: float | None = None
    # The largest |dF| one Newton iterate may ask of a Gauss point (coupling.DemMaterial): beyond it the
    # iterate is refused before any REV run (a diverging iterate), which line search then shortens.
    max_increment: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in TANGENTS:
            raise CaseError(f"tangent.kind = {self.kind!r}: expected one of {', '.join(TANGENTS)}")
        if self.delta is not None:
            _positive(self.delta, "tangent.delta")
        if self.max_increment is not None:
            _positive(self.max_increment, "tangent.max_increment")


@dataclass(frozen=True)
class PoolConfig:
    kind: str = "process"
    workers: int | None = None
    dedupe: bool = True
    heterogeneous_seeds: bool = False

    def __post_init__(self) -> None:
        if self.kind not in POOLS:
            raise CaseError(f"pool.kind = {self.kind!r}: expected one of {', '.join(POOLS)}")
        if self.workers is not None:
            _positive(self.workers, "pool.workers")


@dataclass(frozen=True)
class OutputConfig:
    checkpoint_every: int = 5
    field_steps: tuple[int, ...] = ()
    xdmf: bool = True

    def __post_init__(self) -> None:
        _positive(self.checkpoint_every, "output.checkpoint_every")
        for i, s in enumerate(self.field_steps):
            _positive(s, f"output.field_steps[{i}]", strict=False)


@dataclass(frozen=True)
class DirectConfig:
    """The direct-DEM reference: the same path on one REV in YADE alone."""

    path: str = "none"
    n_records: int = 30
    lateral_stress: float = 1.0  # in units of rev.sigma0 (drained path)
    # "stress": sigma_xy held at 0, as on the specimen's shear-free boundaries; "strain": F_xy = 0.
    shear: str = "stress"

    def __post_init__(self) -> None:
        if self.path not in DIRECT_PATHS:
            raise CaseError(f"direct.path = {self.path!r}: expected one of {', '.join(DIRECT_PATHS)}")
        if self.shear not in SHEAR_CONTROLS:
            raise CaseError(f"direct.shear = {self.shear!r}: expected one of {', '.join(SHEAR_CONTROLS)}")
        _positive(self.n_records, "direct.n_records")
        _positive(self.lateral_stress, "direct.lateral_stress")


@dataclass(frozen=True)
class CaseConfig:
    """A resolved, validated case. ``raw`` is the merged table it was built from (for config.toml)."""

    name: str
    description: str
    mesh: MeshConfig
    boundary: tuple[BoundaryConfig, ...]
    loading: LoadingConfig
    rev: dict
    tangent: TangentConfig
    solver: dict
    pool: PoolConfig
    output: OutputConfig
    direct: DirectConfig
    source: str = ""
    preset: str | None = None
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def sigma0(self) -> float:
        return float(self.rev.get("sigma0", _rev_default("sigma0", 1e5)))

    @property
    def homogeneous(self) -> bool:
        """True when the boundary conditions give a homogeneous field, so that the direct DEM is its twin.

        A face both displaced (platen) and held in the other component (a rough platen) is not
        homogeneous; neither is a mesh read from a file.
        """
        if self.direct.path == "none" or self.mesh.file is not None:
            return False
        platen_sets = {b.set for b in self.boundary if b.platen is not None}
        return not any(b.fix is not None and b.set in platen_sets for b in self.boundary)

    def platen(self) -> BoundaryConfig:
        return next(b for b in self.boundary if b.platen is not None)

    def title(self) -> str:
        """A one-line summary of the case parameters for figure titles."""
        rev = self.rev
        qs = rev.get("quasi_static", {})
        parts = [
            self.name,
            f"{self.mesh.nx}x{self.mesh.ny} {self.mesh.element}"
            if self.mesh.file is None
            else Path(self.mesh.file).name,
            f"N={rev.get('n_discs', _rev_default('n_discs', 400))}",
            f"kappa={rev.get('kappa', _rev_default('kappa', 1000))}",
            f"mu={rev.get('friction', _rev_default('friction', 0.5))}",
            f"{self.loading.n_steps} steps",
            f"tangent={self.tangent.kind}",
        ]
        if qs:
            parts.append(",".join(f"{k}={v}" for k, v in sorted(qs.items())))
        return ", ".join(parts)


SECTIONS = (
    "name",
    "description",
    "mesh",
    "boundary",
    "loading",
    "rev",
    "tangent",
    "solver",
    "pool",
    "output",
    "direct",
    "presets",
)


# ----------------------------------------------------------------------------------------------
# The REV and solver sections follow the real classes of yade_rev and fem (introspected)
# ----------------------------------------------------------------------------------------------
def _rev_classes() -> tuple[type | None, type | None]:
    try:
        import yade_rev
    except ImportError:  # pragma: no cover - the foundation test covers a missing YADE
        return None, None
    return getattr(yade_rev, "RevSpec", None), getattr(yade_rev, "QuasiStatic", None)


def _rev_default(name: str, fallback: Any) -> Any:
    spec_cls, _ = _rev_classes()
    if spec_cls is not None:
        for f in dataclasses.fields(spec_cls):
            if f.name == name and f.default is not dataclasses.MISSING:
                return f.default
    return fallback


def _check_against(cls: type | None, data: dict, where: str) -> None:
    """Unknown keys of ``data`` (a pass-through table) against dataclass ``cls``'s fields."""
    if cls is None or not dataclasses.is_dataclass(cls):
        return
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    _check_keys(data, names, where)


def build_rev_spec(rev: dict) -> Any:
    """The ``yade_rev.RevSpec`` of a [rev] table (QuasiStatic nested, effects as a tuple)."""
    spec_cls, qs_cls = _rev_classes()
    if spec_cls is None:
        raise CaseError("yade_rev.RevSpec is not available: the REV package is not installed yet")
    kwargs = dict(rev)
    if "quasi_static" in kwargs:
        qs = kwargs.pop("quasi_static")
        if qs_cls is None:
            raise CaseError("rev.quasi_static given but yade_rev.QuasiStatic does not exist")
        kwargs["quasi_static"] = _call(qs_cls, qs, "rev.quasi_static")
    if "effects" in kwargs:
        kwargs["effects"] = tuple(kwargs["effects"])
    return _call(spec_cls, kwargs, "rev")


def _call(cls: type, kwargs: dict, where: str) -> Any:
    """Construct another package's validated dataclass, turning its errors into one CaseError."""
    try:
        return cls(**kwargs)
    except CaseError:
        raise
    except (TypeError, ValueError) as exc:
        raise CaseError(f"[{where}] {exc}") from exc


def _solver_classes() -> tuple[type | None, type | None]:
    try:
        from fem import solver
    except ImportError:
        return None, None
    return getattr(solver, "NewtonSettings", None), getattr(solver, "Stepping", None)


# ----------------------------------------------------------------------------------------------
# Loading, merging and overriding
# ----------------------------------------------------------------------------------------------
def list_cases() -> list[Path]:
    """The case files shipped in cases/."""
    return sorted(CASES_DIR.glob("*.toml"))


def find_case(name_or_file: str) -> Path:
    """A case name (``oedometer``) or a path to a TOML file."""
    path = Path(name_or_file)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise CaseError(f"case file {name_or_file!r} does not exist")
        return path
    candidate = CASES_DIR / f"{name_or_file}.toml"
    if candidate.is_file():
        return candidate
    known = ", ".join(p.stem for p in list_cases())
    raise CaseError(f"unknown case {name_or_file!r}: expected one of {known} or a path to a .toml file")


def parse_value(text: str) -> Any:
    """An override's value as TOML (``100``, ``0.5``, ``true``, ``"forward"``, ``[1, 2]``); else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_override(item: str) -> tuple[str, Any]:
    """``"rev.n_discs=100"`` -> ``("rev.n_discs", 100)``."""
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise CaseError(f"override {item!r}: expected KEY=VALUE with a dotted key, e.g. rev.n_discs=100")
    return key, parse_value(value.strip())


def apply_overrides(data: dict, overrides: typing.Iterable[tuple[str, Any]], origin: str) -> dict:
    """Set dotted keys in a nested table; only keys of known sections are accepted."""
    data = copy.deepcopy(data)
    for key, value in overrides:
        parts = key.split(".")
        if parts[0] not in SECTIONS or parts[0] in ("presets", "boundary"):
            allowed = ", ".join(s for s in SECTIONS if s not in ("presets", "boundary"))
            raise CaseError(f"{origin}: unknown override key {key!r}: expected a key under one of {allowed}")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise CaseError(f"{origin}: override {key!r}: {part!r} is not a table")
        node[parts[-1]] = value
    return data


def load_case(
    name_or_file: str | Path,
    *,
    preset: str | None = None,
    overrides: typing.Iterable[str | tuple[str, Any]] = (),
) -> CaseConfig:
    """Read, merge (preset, then overrides) and validate one case."""
    path = find_case(str(name_or_file))
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path}: not valid TOML: {exc}") from exc
    presets = data.pop("presets", {})
    if not isinstance(presets, dict):
        raise CaseError(f"{path}: [presets] must be a table of tables")
    if preset is not None:
        if preset not in presets:
            raise CaseError(
                f"{path.name}: unknown preset {preset!r}: expected one of {', '.join(presets) or '(none defined)'}"
            )
        table = presets[preset]
        data = apply_overrides(data, _flatten(table), f"preset {preset!r}")
    pairs = [parse_override(o) if isinstance(o, str) else o for o in overrides]
    data = apply_overrides(data, pairs, "--set")
    return validate(data, source=str(path), preset=preset)


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, Any]]:
    """Preset tables may be written dotted ('"rev.n_discs" = 100') or nested (rev.n_discs = 100)."""
    out: list[tuple[str, Any]] = []
    for key, value in table.items():
        if isinstance(value, dict):
            out.extend(_flatten(value, f"{prefix}{key}."))
        else:
            out.append((f"{prefix}{key}", value))
    return out


def validate(data: dict, *, source: str = "<table>", preset: str | None = None) -> CaseConfig:
    """Check a merged case table and return the CaseConfig (raises CaseError)."""
    _check_keys(data, [s for s in SECTIONS if s != "presets"], "")
    name = _coerce(data.get("name", Path(source).stem), str, "name")
    description = _coerce(data.get("description", ""), str, "description")
    mesh = _build(MeshConfig, data.get("mesh", {}), "mesh")
    raw_bcs = data.get("boundary", [])
    if not isinstance(raw_bcs, list) or not raw_bcs:
        raise CaseError("[[boundary]]: expected at least one boundary condition table")
    boundary = tuple(_build(BoundaryConfig, b, f"boundary[{i}]") for i, b in enumerate(raw_bcs))
    loading = _build(LoadingConfig, data.get("loading", {}), "loading")
    rev = data.get("rev", {})
    if not isinstance(rev, dict):
        raise CaseError(f"[rev] must be a table, got {rev!r}")
    spec_cls, qs_cls = _rev_classes()
    _check_against(spec_cls, rev, "rev")
    if isinstance(rev.get("quasi_static"), dict):
        _check_against(qs_cls, rev["quasi_static"], "rev.quasi_static")
    if spec_cls is not None:
        build_rev_spec(rev)  # the REV's own validation, now, before anything is written
    tangent = _build(TangentConfig, data.get("tangent", {}), "tangent")
    solver = data.get("solver", {})
    if not isinstance(solver, dict):
        raise CaseError(f"[solver] must be a table, got {solver!r}")
    newton_cls, stepping_cls = _solver_classes()
    _check_against(newton_cls, {k: v for k, v in solver.items() if k != "stepping"}, "solver")
    stepping = solver.get("stepping", {})
    if not isinstance(stepping, dict):
        raise CaseError(f"[solver.stepping] must be a table, got {stepping!r}")
    if "n_steps" in stepping:
        raise CaseError("solver.stepping.n_steps: set the number of steps in loading.n_steps")
    _check_against(stepping_cls, stepping, "solver.stepping")
    pool = _build(PoolConfig, data.get("pool", {}), "pool")
    output = _build(OutputConfig, data.get("output", {}), "output")
    direct = _build(DirectConfig, data.get("direct", {}), "direct")
    case = CaseConfig(
        name=name,
        description=description,
        mesh=mesh,
        boundary=boundary,
        loading=loading,
        rev=copy.deepcopy(rev),
        tangent=tangent,
        solver=copy.deepcopy(solver),
        pool=pool,
        output=output,
        direct=direct,
        source=source,
        preset=preset,
        raw=copy.deepcopy(data),
    )
    check_boundaries(case)
    return case


def check_boundaries(case: CaseConfig, available_sets: typing.Iterable[str] | None = None) -> None:
    """Consistency of the boundary conditions (sets exist, no DOF both loaded and prescribed)."""
    if available_sets is None:
        if case.mesh.file is not None:
            return  # checked when the mesh file is read (cases.build.make_mesh)
        available_sets = RECT_SETS
    available = set(available_sets)
    seen: dict[tuple[str, str], str] = {}
    for bc in case.boundary:
        if bc.set not in available:
            raise CaseError(
                f"boundary set {bc.set!r} is not in the mesh: expected one of {', '.join(sorted(available))}"
            )
        if bc.periodic is not None and bc.periodic not in available:
            raise CaseError(
                f"boundary {bc.set}.periodic = {bc.periodic!r} is not in the mesh: "
                f"expected one of {', '.join(sorted(available))}"
            )
        if bc.periodic is not None and any(other.set == bc.periodic for other in case.boundary):
            raise CaseError(
                f"boundary set {bc.periodic!r} is the source of the periodic pair on {bc.set!r}: "
                "expected no other condition on it (give it on the pair)"
            )
        kind = bc.kind
        if kind == "pressure":
            comps = NORMAL_COMPONENT.get(bc.set, "xy")
        else:
            comps = bc.components()
        for comp in comps:
            if (bc.set, comp) in seen:
                raise CaseError(
                    f"boundary set {bc.set!r} component {comp}: "
                    f"both {seen[(bc.set, comp)]} and {kind} given; "
                    f"expected one condition per set and component"
                )
            seen[(bc.set, comp)] = kind
    platens = [b for b in case.boundary if b.platen is not None]
    if len(platens) != 1:
        raise CaseError(f"[[boundary]]: expected exactly one platen (the loaded face), got {len(platens)}")
    iso = [b for b in case.boundary if b.isochoric is not None]
    if len(iso) > 1:
        raise CaseError(f"[[boundary]]: expected at most one isochoric face, got {len(iso)}")
    if iso and iso[0].isochoric == platens[0].platen:
        raise CaseError(
            f"boundary {iso[0].set}.isochoric = {iso[0].isochoric!r}: expected the component normal to the "
            f"platen's ({platens[0].platen!r})"
        )


# ----------------------------------------------------------------------------------------------
# Writing the resolved case back (tomllib only reads)
# ----------------------------------------------------------------------------------------------
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _toml_table(table: dict, prefix: str, lines: list[str]) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and not _is_table_list(v)}
    if prefix:
        lines.append(f"\n[{prefix}]")
    for key, value in scalars.items():
        lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in table.items():
        sub = f"{prefix}.{_toml_key(key)}" if prefix else _toml_key(key)
        if isinstance(value, dict):
            _toml_table(value, sub, lines)
        elif _is_table_list(value):
            for item in value:
                lines.append(f"\n[[{sub}]]")
                for k, v in item.items():
                    lines.append(f"{_toml_key(k)} = {_toml_value(v)}")


def _is_table_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else _toml_value(key)


def dumps(data: dict) -> str:
    """A TOML text for a nested table of scalars, lists, tables and arrays of tables."""
    lines: list[str] = []
    _toml_table(data, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def resolved_table(case: CaseConfig) -> dict:
    """The merged table of a case (what config.toml holds): preset and overrides applied."""
    data = copy.deepcopy(case.raw)
    data["name"] = case.name
    return data
