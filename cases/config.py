"""Case files: a small, validated TOML format, one file per test, built once into typed objects.

A case is read with :mod:`tomllib`, laid over its base file when it names one (``base = "mine.toml"``),
merged with an optional preset (``[presets.NAME]``, a table of dotted overrides) and with command-line
overrides (``--set rev.n_discs=100``), laid over its solver preset (``solver.preset``, cases.solver_preset:
the numerical settings, in code), then built section by section
into one frozen :class:`CaseConfig`: the case's own sections (:mod:`cases.sections`) and the other
packages' settings objects, ``yade_rev.RevSpec``, ``fem.solver.NewtonSettings`` and ``Stepping``, built
here once (validated by their own classes, without loading YADE). Every problem raises
:class:`CaseError` with one line naming the key, the value and what was expected.
:func:`config_text` writes the resolved case back from the typed objects (a run's config.toml);
it loads back to an equal CaseConfig.

Sections (see ``cases/*.toml`` for complete examples)::

    base, name, description  strings (base: a file, next to this one or in cases/, whose tables this
                                     file overrides key by key)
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
    [tangent]   kind (forward | central | modified | lagged | secant | elastic), delta, max_dF, step_chord (secant)
    [solver]    preset (dem | strict) and the fields of fem.solver.NewtonSettings; [solver.stepping] those of
                fem.solver.Stepping but n_steps (it comes from [loading])
    [pool]      kind (process | inprocess | mpi), workers, dedupe, heterogeneous_seeds, settle_drift, settle_windows
    [output]    checkpoint_every, field_steps or field_strains (the steps whose Gauss-point fields are mapped;
                an override of one drops the other)
    [direct]    path (oedometer | drained | undrained | none), n_records, lateral_stress, shear
    [material]  kind (dem | elastic: a second's check of a mesh without YADE), bulk_modulus, shear_modulus
    [regularisation] kind (none | second-gradient), modulus (D in rev.sigma0 x length^2), penalty (rev.sigma0)
    [presets.X] dotted overrides, e.g. "rev.n_discs" = 100
"""

from __future__ import annotations

import copy
import re
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cases.dem_sections import POOLS, TANGENTS, PoolConfig, TangentConfig
from cases.errors import CaseError
from cases.overrides import parse_override
from cases.schema import build, check_keys, coerce, dumps, merged, table_of
from cases.sections import (
    COMPONENTS,
    DIRECT_PATHS,
    ELEMENTS,
    RECT_SETS,
    BoundaryConfig,
    DirectConfig,
    LoadingConfig,
    MaterialConfig,
    MeshConfig,
    OutputConfig,
    RegularisationConfig,
    SelectiveConfig,
    check_boundaries,
)
from cases.solver_preset import preset_name, preset_table
from fem.solver import NewtonSettings, Stepping
from yade_rev.spec import QuasiStatic, RevSpec

__all__ = [
    "COMPONENTS",
    "DIRECT_PATHS",
    "ELEMENTS",
    "POOLS",
    "TANGENTS",
    "BoundaryConfig",
    "CaseConfig",
    "CaseError",
    "check_boundaries",
    "config_text",
    "find_case",
    "list_cases",
    "load_case",
    "validate",
]

CASES_DIR = Path(__file__).resolve().parent
#: What a case name may be (it names the default run folder runs/NAME).
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
SECTIONS = tuple(
    "name description mesh boundary loading rev tangent solver pool selective output direct material "
    "regularisation presets".split()
)
#: Keys of [output] of which a case gives one: an override of either drops the other (the file's, its base's).
ALTERNATIVES = {"field_steps": "field_strains", "field_strains": "field_steps"}
#: Keys that changed their name or went away: refused with the reason (old run folders say which).
RETIRED = {
    "tangent.max_increment": "renamed tangent.max_dF (the |dF| guard of one iterate; "
    "solver.stepping.max_increment is the largest load step)",
    "output.xdmf": "removed: fields.xdmf is always written",
}


@dataclass(frozen=True)
class CaseConfig:
    """A resolved, validated case: every setting of a run, typed, built once when the case is loaded.

    ``source`` (the file read) and ``preset`` (the preset applied) say where it came from; they do
    not take part in equality (a run's config.toml, read back, is the same case).
    """

    name: str
    description: str
    mesh: MeshConfig
    boundary: tuple[BoundaryConfig, ...]
    loading: LoadingConfig
    rev_spec: RevSpec
    tangent: TangentConfig
    newton: NewtonSettings
    stepping: Stepping
    pool: PoolConfig
    output: OutputConfig
    direct: DirectConfig
    material: MaterialConfig = field(default_factory=MaterialConfig)
    regularisation: RegularisationConfig = field(default_factory=RegularisationConfig)
    selective: SelectiveConfig = field(default_factory=SelectiveConfig)
    solver_preset: str = "dem"
    source: str = field(default="", compare=False)
    preset: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        # The name becomes the default run folder (runs/NAME) and file names: no path in it.
        if not SAFE_NAME.fullmatch(self.name):
            raise CaseError(
                f"name = {self.name!r}: expected letters, digits, '.', '_' or '-' (no path), e.g. 'my-test'"
            )

    @property
    def sigma0(self) -> float:
        return self.rev_spec.sigma0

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
        spec = self.rev_spec
        mesh = self.mesh
        parts = [
            self.name,
            f"{mesh.nx}x{mesh.ny} {mesh.element}" if mesh.file is None else Path(mesh.file).name,
            f"N={spec.n_discs}",
            f"kappa={spec.kappa}",
            f"mu={spec.friction}",
            f"{self.loading.n_steps} steps",
            f"tangent={self.tangent.kind}",
        ]
        default = table_of(QuasiStatic())
        changed = {k: v for k, v in table_of(spec.quasi_static).items() if v != default[k]}
        if changed:
            parts.append(",".join(f"{k}={v}" for k, v in sorted(changed.items())))
        return ", ".join(parts)


# ----------------------------------------------------------------------------------------------
# Finding, reading, merging and overriding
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
        if parts[:-1] == ["output"] and parts[-1] in ALTERNATIVES:
            node.pop(ALTERNATIVES[parts[-1]], None)
    return data


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, Any]]:
    """Preset tables may be written dotted ('"rev.n_discs" = 100') or nested (rev.n_discs = 100)."""
    out: list[tuple[str, Any]] = []
    for key, value in table.items():
        if isinstance(value, dict):
            out.extend(_flatten(value, f"{prefix}{key}."))
        else:
            out.append((f"{prefix}{key}", value))
    return out


def read_table(path: Path, _chain: tuple[Path, ...] = ()) -> dict:
    """One case file's table laid over its base file's: ``base`` next to the case file, else in cases/
    (a base may have a base; no presets in a base)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise CaseError(f"{path}: not UTF-8 text (byte {exc.start}): expected a TOML case file") from exc
    except OSError as exc:
        raise CaseError(f"{path}: cannot be read ({exc.strerror})") from exc
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise CaseError(f'{path.name}: base = {base!r}: expected a file name, e.g. "base.toml"')
    # Next to the case file, else a shipped base (a copied case file keeps the shipped base).
    base_path = next((p.resolve() for p in (path.parent / base, CASES_DIR / base) if p.is_file()), path.parent / base)
    if base_path in _chain or base_path == path.resolve():
        raise CaseError(f"{path.name}: base = {base!r} includes itself")
    if not base_path.is_file():
        if base == "base.toml":
            raise CaseError(
                f'{path.name}: base = "base.toml": no such file {base_path}; the shipped base is gone, its '
                "settings are the solver preset's (solver.preset): expected no base line"
            )
        raise CaseError(f"{path.name}: base = {base!r}: no such file {base_path}")
    shared = read_table(base_path, (*_chain, path.resolve()))
    if "presets" in shared:
        raise CaseError(f"{base_path.name}: a base file holds no [presets]: expected them in the case file")
    return merged(shared, data)


def load_case(
    name_or_file: str | Path,
    *,
    preset: str | None = None,
    overrides: typing.Iterable[str | tuple[str, Any]] = (),
) -> CaseConfig:
    """Read (base, case file), merge (preset, then overrides) and validate one case."""
    path = find_case(str(name_or_file))
    data = read_table(path)
    presets = data.pop("presets", {})
    if not isinstance(presets, dict):
        raise CaseError(f"{path}: [presets] must be a table of tables")
    if preset is not None:
        if preset not in presets:
            raise CaseError(
                f"{path.name}: unknown preset {preset!r}: expected one of {', '.join(presets) or '(none defined)'}"
            )
        data = apply_overrides(data, _flatten(presets[preset]), f"preset {preset!r}")
    pairs = [parse_override(o) if isinstance(o, str) else o for o in overrides]
    data = apply_overrides(data, pairs, "--set")
    return validate(data, source=str(path), preset=preset)


# ----------------------------------------------------------------------------------------------
# Validation: from the merged table to the typed case
# ----------------------------------------------------------------------------------------------
def _table(data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise CaseError(f"[{key}] must be a table, got {value!r}")
    return value


def _refuse_retired(data: dict) -> None:
    for dotted, why in RETIRED.items():
        section, key = dotted.split(".")
        if isinstance(data.get(section), dict) and key in data[section]:
            raise CaseError(f"{dotted}: {why}")


def _solver_settings(data: dict, loading: LoadingConfig) -> tuple[NewtonSettings, Stepping]:
    solver = _table(data, "solver")
    stepping = _table(solver, "stepping")
    if "n_steps" in stepping:
        raise CaseError("solver.stepping.n_steps: set the number of steps in loading.n_steps")
    newton = build(NewtonSettings, {k: v for k, v in solver.items() if k not in ("stepping", "preset")}, "solver")
    return newton, build(Stepping, stepping, "solver.stepping", n_steps=loading.n_steps)


def _check_drift_floor(case: CaseConfig) -> None:
    """Refuse a noise-floor setting of [solver] that no REV noise feeds: REVs that do not relax measure their
    noise only with pool.drift_floor."""
    if case.pool.drift_floor or case.rev_spec.quasi_static.relaxes:
        return
    for key in ("floor_acceptance", "floor_multiple"):
        value = getattr(case.newton, key)
        if value is not None:
            raise CaseError(
                f"solver.{key} = {value!r} reads the REVs' drift floor: set pool.drift_floor = true "
                "(REVs that do not relax measure no other noise)"
            )


def validate(data: dict, *, source: str = "<table>", preset: str | None = None) -> CaseConfig:
    """Check a merged case table and return the CaseConfig (raises CaseError)."""
    check_keys(data, [s for s in SECTIONS if s != "presets"], "")
    _refuse_retired(data)
    solver_preset = preset_name(data)
    data = merged(preset_table(solver_preset, data), data)
    raw_bcs = data.get("boundary", [])
    if not isinstance(raw_bcs, list) or not raw_bcs:
        raise CaseError("[[boundary]]: expected at least one boundary condition table")
    loading = build(LoadingConfig, _table(data, "loading"), "loading")
    newton, stepping = _solver_settings(data, loading)
    case = CaseConfig(
        name=coerce(data.get("name", Path(source).stem), str, "name"),
        description=coerce(data.get("description", ""), str, "description"),
        mesh=build(MeshConfig, _table(data, "mesh"), "mesh"),
        boundary=tuple(build(BoundaryConfig, b, f"boundary[{i}]") for i, b in enumerate(raw_bcs)),
        loading=loading,
        rev_spec=build(RevSpec, _table(data, "rev"), "rev"),
        tangent=build(TangentConfig, _table(data, "tangent"), "tangent"),
        newton=newton,
        stepping=stepping,
        pool=build(PoolConfig, _table(data, "pool"), "pool"),
        output=build(OutputConfig, _table(data, "output"), "output"),
        direct=build(DirectConfig, _table(data, "direct"), "direct"),
        material=build(MaterialConfig, _table(data, "material"), "material"),
        regularisation=build(RegularisationConfig, _table(data, "regularisation"), "regularisation"),
        selective=build(SelectiveConfig, _table(data, "selective"), "selective"),
        solver_preset=solver_preset,
        source=source,
        preset=preset,
    )
    if case.mesh.file is None:  # a mesh file's sets are checked when it is read (cases.build.make_mesh)
        check_boundaries(case.boundary, RECT_SETS)
    _check_drift_floor(case)
    return case


# ----------------------------------------------------------------------------------------------
# Writing the resolved case back, from the typed objects
# ----------------------------------------------------------------------------------------------
def case_table(case: CaseConfig) -> dict:
    """The resolved case as a table of every setting (what config.toml holds; loads back equal)."""
    return {
        "name": case.name,
        "description": case.description,
        "mesh": table_of(case.mesh),
        "boundary": [table_of(b) for b in case.boundary],
        "loading": table_of(case.loading),
        "rev": table_of(case.rev_spec),
        "tangent": table_of(case.tangent),
        "solver": {
            "preset": case.solver_preset,
            **table_of(case.newton),
            "stepping": table_of(case.stepping, skip=("n_steps",)),
        },
        "pool": table_of(case.pool),
        "output": table_of(case.output),
        "direct": table_of(case.direct),
        "material": table_of(case.material),
        "regularisation": table_of(case.regularisation),
        "selective": table_of(case.selective),
    }


def config_text(case: CaseConfig) -> str:
    """The text of a run's config.toml: where the case came from, then every resolved setting."""
    origin = f"# resolved case: {case.source}" + (f", preset {case.preset!r}" if case.preset else "")
    return origin + "\n" + dumps(case_table(case))
