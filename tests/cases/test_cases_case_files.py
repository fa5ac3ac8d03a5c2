"""Case files load and validate; bad input is refused with one line naming the problem."""

from __future__ import annotations

import pytest

from cases.config import CaseError, case_table, config_text, list_cases, load_case, validate
from cases.overrides import parse_override
from tests.cases.helpers import ROOT

PAPER = ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained")


#: Shipped beyond the paper: the heterogeneous specimen that localises, a footing and a retaining wall.
BEYOND = ("biaxial-drained-localising", "footing", "retaining-wall")


def test_the_four_paper_cases_are_shipped():
    assert sorted(p.stem for p in list_cases()) == sorted(PAPER + BEYOND)


def test_the_localising_case_gives_every_gauss_point_its_own_sample():
    from cases.runner import pool_options

    case = load_case("biaxial-drained-localising")
    assert (case.mesh.nx, case.mesh.ny, case.mesh.height) == (4, 8, 2.0) and case.rev_spec.n_discs == 100
    seeds = pool_options(case, 128)["seeds"]
    assert len(set(seeds)) == 128
    coarse = load_case("biaxial-drained-localising", preset="coarse")
    assert (coarse.mesh.nx, coarse.mesh.ny) == (2, 4) and coarse.rev_spec == case.rev_spec
    medium = load_case("biaxial-drained-localising", preset="medium")
    assert (medium.mesh.nx, medium.mesh.ny) == (3, 6) and medium.rev_spec == case.rev_spec
    # Every mesh runs the one solver preset: none accepts a step above twice the tolerance or stabilises.
    assert case.newton == medium.newton == coarse.newton == load_case("biaxial-drained-rough").newton
    assert case.newton.floor_acceptance is None and case.newton.stabilisation is None
    assert not case.homogeneous


def test_a_case_accepting_steps_at_the_drift_floor_must_measure_it():
    """pool.drift_floor reaches coupling.DemSettings as the case gives it (off in the preset); a case whose
    solver reads a noise floor that its REVs (no relaxation, no drift floor) would not measure is refused,
    naming the key."""
    from cases.runner import dem_settings

    assert dem_settings(load_case("biaxial-drained-rough")).drift_floor is False
    floor = load_case("biaxial-drained-rough", overrides=["solver.floor_acceptance=3.0", "pool.drift_floor=true"])
    assert dem_settings(floor).drift_floor is True
    for key in ("floor_acceptance", "floor_multiple"):
        expected = rf"solver.{key} = 3.0 reads the REVs' drift floor: set pool.drift_floor = true"
        with pytest.raises(CaseError, match=expected):
            load_case("biaxial-drained-lubricated", overrides=[f"solver.{key}=3.0"])
    # A protocol that relaxes measures its noise in its relaxation: no drift floor needed.
    relaxed = ["rev.quasi_static.max_relax_steps=20000", "solver.floor_acceptance=3.0"]
    assert load_case("biaxial-drained-rough", overrides=relaxed).newton.floor_acceptance == 3.0


@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("preset", [None, "quick"])
def test_case_file_loads_and_validates(name, preset):
    case = load_case(name, preset=preset)
    assert case.name == name
    assert case.platen().set == "top"
    if preset == "quick":
        assert case.rev_spec.n_discs == 100
        # make run's default case is one element; the others keep the paper's mesh
        size = (1, 1) if name == "biaxial-drained-lubricated" else (2, 2)
        assert (case.mesh.nx, case.mesh.ny, case.mesh.element) == (*size, "Q8")
    else:
        assert case.rev_spec.n_discs == 400
        assert (case.mesh.nx, case.mesh.ny, case.mesh.element) == (2, 2, "Q8")  # the paper's 4 Q8 elements


def test_homogeneity_follows_the_boundary_conditions():
    assert load_case("oedometer").homogeneous
    assert load_case("biaxial-drained-lubricated").homogeneous
    assert load_case("biaxial-undrained").homogeneous
    assert not load_case("biaxial-drained-rough").homogeneous


def test_overrides_are_typed():
    case = load_case("oedometer", overrides=["rev.n_discs=60", 'tangent.kind="central"', "pool.kind=inprocess"])
    assert case.rev_spec.n_discs == 60 and case.tangent.kind == "central" and case.pool.kind == "inprocess"
    assert parse_override("output.field_steps=[1, 2]") == ("output.field_steps", [1, 2])


BAD = [
    (["rev.n_dics=100"], "unknown key rev.n_dics"),
    (["loading.n_step=3"], "unknown key loading.n_step"),
    (["nosuch.key=3"], "unknown override key 'nosuch.key'"),
    (['loading.n_steps="ten"'], "loading.n_steps = 'ten'"),
    (["loading.n_steps=2.5"], "expected int"),
    (["rev.n_discs=-5"], "RevSpec.n_discs = -5"),
    (["tangent.kind=broyden"], "tangent.kind = 'broyden'"),
    (["mesh.element=T4"], "mesh.element = 'T4'"),
    (["loading.axial_strain=0.9"], "loading.axial_strain = 0.9"),
    (["noequals"], "expected KEY=VALUE"),
    (["solver.max_iterations=0"], "[solver] max_iterations must be an integer >= 1"),
    (["solver.stepping.n_steps=3"], "set the number of steps in loading.n_steps"),
    (["solver.stepping.cut_factor=2"], "cut_factor must lie in (0, 1)"),
    (["rev.quasi_static.min_step=3"], "unknown key rev.quasi_static.min_step"),
    (["tangent.max_increment=0.01"], "tangent.max_increment: renamed tangent.max_dF"),
    (["output.xdmf=false"], "output.xdmf: removed"),
    (["tangent.max_dF=-1"], "tangent.max_dF = -1"),
]


@pytest.mark.parametrize(("overrides", "message"), BAD)
def test_bad_overrides_name_the_problem(overrides, message):
    with pytest.raises(CaseError) as info:
        load_case("biaxial-drained-lubricated", overrides=overrides)
    text = str(info.value)
    assert message in text and "\n" not in text


def _table(**changes):
    data = case_table(load_case("biaxial-drained-lubricated"))
    data.update(changes)
    return data


@pytest.mark.parametrize(
    ("boundary", "message"),
    [
        (
            [{"set": "bottom", "fix": "y"}, {"set": "middle", "fix": "x"}, {"set": "top", "platen": "y"}],
            "set 'middle' is not in the mesh",
        ),
        (
            [{"set": "left", "pressure": 1.0}, {"set": "left", "fix": "x"}, {"set": "top", "platen": "y"}],
            "both pressure and fix",
        ),
        ([{"set": "top", "platen": "y"}, {"set": "top", "fix": "y"}], "both platen and fix"),
        ([{"set": "bottom", "fix": "y"}], "exactly one platen"),
        ([{"set": "top", "platen": "y", "fix": "x"}], "exactly one of fix, platen, pressure, isochoric, periodic"),
        ([{"set": "top", "platen": "y"}, {"set": "right", "periodic": "lft"}], "right.periodic = 'lft' is not in"),
        ([{"set": "top", "platen": "y"}, {"set": "right", "periodic": "right"}], "expected the opposite set"),
        ([{"set": "top", "platen": "y"}, {"set": "right", "periodic": "left", "fix": "x"}], "(or periodic with"),
        (
            [{"set": "top", "platen": "y"}, {"set": "right", "periodic": "left"}, {"set": "left", "pressure": 1.0}],
            "'left' is the source of the periodic pair on 'right'",
        ),
        ([{"set": "top", "platen": "z"}], "expected 'x' or 'y'"),
        ([{"set": "top", "platen": "y", "friction": 1}], "unknown key boundary[0].friction"),
        ([{"set": "top", "platen": "y"}, {"set": "left", "isochoric": "y"}], "normal to the platen"),
    ],
)
def test_inconsistent_boundary_conditions_are_refused(boundary, message):
    with pytest.raises(CaseError, match=None) as info:
        validate(_table(boundary=boundary))
    assert message in str(info.value)


def test_unknown_case_and_preset():
    with pytest.raises(CaseError, match="unknown case 'triaxial'"):
        load_case("triaxial")
    with pytest.raises(CaseError, match="unknown preset 'slow'"):
        load_case("oedometer", preset="slow")


@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("preset", [None, "quick"])
def test_config_toml_round_trips(tmp_path, name, preset):
    """A run's config.toml, written from the typed case, loads back to an equal case."""
    case = load_case(name, preset=preset)
    path = tmp_path / "config.toml"
    path.write_text(config_text(case))
    again = load_case(path)
    assert again == case
    assert path.read_text().splitlines()[1:] == config_text(again).splitlines()[1:]  # and writes the same text


def test_config_toml_round_trips_with_overrides(tmp_path):
    case = load_case(
        "biaxial-drained-rough",
        preset="quick",
        overrides=[
            "rev.seed=3",
            "rev.quasi_static.min_relax_steps=50",
            "rev.quasi_static.max_relax_steps=500",
            "solver.stepping.max_increment=0.2",
        ],
    )
    path = tmp_path / "config.toml"
    path.write_text(config_text(case))
    again = load_case(path)
    assert again == case and again.rev_spec.quasi_static.min_relax_steps == 50
    assert again != load_case("biaxial-drained-rough", preset="quick")  # the comparison can fail


def test_mesh_file_without_the_named_sets(tmp_path):
    """A gmsh file whose physical groups do not name the case's boundaries is refused."""
    import meshio
    import numpy as np

    from cases.build import prepare

    mesh_path = tmp_path / "square.msh"
    points = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    cells = [("quad", np.array([[0, 1, 2, 3]])), ("line", np.array([[0, 1]]))]
    m = meshio.Mesh(
        points,
        cells,
        cell_data={
            "gmsh:physical": [np.array([1]), np.array([2])],
            "gmsh:geometrical": [np.array([1]), np.array([2])],
        },
        field_data={"domain": np.array([1, 2]), "base": np.array([2, 1])},
    )
    meshio.write(mesh_path, m, file_format="gmsh22", binary=False)
    case = load_case("biaxial-drained-lubricated", overrides=[f'mesh.file="{mesh_path}"', 'mesh.element="Q4"'])
    with pytest.raises(CaseError, match="is not in the mesh: expected one of base"):
        prepare(case)


def test_field_strains_or_field_steps_not_both(tmp_path):
    """A file gives one of the two; an override of one replaces the other (the bench's field_steps on the rough
    case, which maps by strain)."""
    case = load_case("biaxial-drained-localising")
    assert case.output.field_strains == (0.01, 0.025, 0.05) and case.output.field_steps == ()
    case = load_case("biaxial-drained-rough", overrides=["output.field_steps=[1]"])
    assert (case.output.field_steps, case.output.field_strains) == ((1,), ())
    case = load_case("biaxial-drained-rough", preset="quick", overrides=["output.field_steps=[2]"])
    assert (case.output.field_steps, case.output.field_strains) == ((2,), ())
    path = tmp_path / "both.toml"
    text = (ROOT / "cases" / "biaxial-drained-localising.toml").read_text()
    path.write_text(text.replace("[output]\n", "[output]\nfield_steps = [1]\n"))  # its base is found in cases/
    with pytest.raises(CaseError, match="not both"):
        load_case(path)
    with pytest.raises(CaseError, match="field_strains"):
        load_case("biaxial-drained-localising", overrides=["output.field_strains=[-0.01]"])
