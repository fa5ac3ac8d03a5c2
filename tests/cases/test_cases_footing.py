"""The footing and retaining-wall cases: their case files, the loading of a boundary-value problem (a
displacement on any named set, the surcharge, the figure's axes), bad input, and a tiny real run of each
that writes the load-displacement figure with its closed-form line and the printed ratio.

The module is YADE-free but for the real runs, marked needs_yade.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from cases import build, bvp, references
from cases.cli import main
from cases.config import CASES_DIR, load_case
from cases.errors import CaseError
from cases.runner import run_case
from fem import boundary as fb
from tests.cases.helpers import cli

BVP_CASES = {"footing": ("footing", 1, -0.01, 0.1), "retaining-wall": ("wall", 0, 0.02, 0.2)}
OLD_CASES = ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained")


@pytest.mark.parametrize("name", sorted(BVP_CASES))
@pytest.mark.parametrize("preset", [None, "quick"])
def test_the_case_files_load_and_their_meshes_carry_the_sets(name, preset):
    kind, comp, displacement, length = BVP_CASES[name]
    if (name, preset) == ("retaining-wall", "quick"):
        displacement = 0.006  # the quick wall stops at 3 % of H, past its passive limit
    case = load_case(name, preset=preset)
    assert (case.loading.kind, case.loading.displacement, case.loading.reference_length) == (kind, displacement, length)
    assert case.loading.surcharge == "surface" and case.direct.path == "drained"
    mesh = build.prepare(case)
    assert mesh.element_type == "T6"
    assert ("coarse" in case.mesh.file) == (preset == "quick")
    loaded = [c for c in build.conditions(case, mesh) if isinstance(c, fb.Dirichlet) and c.value != 0.0]
    assert [(c.node_set, c.component, c.value) for c in loaded] == [(case.platen().set, comp, displacement)]


@pytest.mark.parametrize("name", OLD_CASES)
def test_an_element_test_keeps_its_platen_displacement(name):
    """No loading.kind: the platen still moves by -axial_strain * H0 (the golden file holds the rest)."""
    case = load_case(name)
    assert case.loading.kind is None and case.loading.displacement is None
    mesh = build.prepare(case)
    comp = 0 if case.platen().platen == "x" else 1
    on_platen = [
        c for c in build.conditions(case, mesh) if isinstance(c, fb.Dirichlet) and c.node_set == case.platen().set
    ]
    value = [c.value for c in on_platen]
    assert -case.loading.axial_strain * float(np.ptp(mesh.nodes[:, comp])) in value


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["loading.kind='pile'"], "loading.kind = 'pile': expected one of footing, wall"),
        (["loading.reference_length=-0.1"], "loading.reference_length"),
        (["loading.displacement=0.0"], "loading.displacement = 0.0: expected a signed, non-zero length"),
        (["direct.axial_strain=0.7"], "direct.axial_strain = 0.7"),
    ],
)
def test_bad_loading_settings_are_one_line(overrides, message):
    with pytest.raises(CaseError, match=re.escape(message)):
        load_case("footing", preset="quick", overrides=overrides)


def test_a_bvp_setting_without_a_kind_is_refused():
    with pytest.raises(CaseError, match=re.escape("loading.surcharge needs loading.kind")):
        load_case("oedometer", overrides=["loading.surcharge='top'"])


def _with_inner_group(tmp_path: Path) -> Path:
    """footing-coarse.msh with one more physical line group, "inner": an edge between two triangles."""
    from fem.elements import ELEMENT_EDGES
    from fem.mesh_files import read

    source = CASES_DIR / "meshes" / "footing-coarse.msh"
    mesh = read(source)
    edges = mesh.elements[:, ELEMENT_EDGES["T6"]].reshape(-1, 3)
    pairs = np.sort(edges[:, :2], axis=1)
    _, first, counts = np.unique(pairs, axis=0, return_index=True, return_counts=True)
    inner = edges[first[counts == 2][0]]
    text = source.read_text()
    nodes = text.split("$Nodes\n")[1].split("$EndNodes")[0].splitlines()[1:]
    ids = {tuple(np.round([float(v) for v in line.split()[1:3]], 12)): line.split()[0] for line in nodes}
    tags = [ids[tuple(np.round(mesh.nodes[i], 12))] for i in inner]
    head, rest = text.split("$Elements\n")
    count, body = rest.split("\n", 1)
    n = int(count) + 1
    text = head + f"$Elements\n{n}\n" + body.replace("$EndElements", f"{n} 8 2 7 7 {' '.join(tags)}\n$EndElements")
    text = text.replace("$PhysicalNames\n6\n", '$PhysicalNames\n7\n1 7 "inner"\n')
    path = tmp_path / "inner.msh"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "overrides, message",
    [
        ([], "the loaded set 'inner' is not on the mesh's boundary"),
        (["loading.surcharge='footing'"], "loading.surcharge = 'footing': expected a set with a pressure"),
    ],
)
def test_a_loaded_set_inside_the_mesh_or_a_surcharge_without_pressure_writes_nothing(tmp_path, overrides, message):
    mesh = _with_inner_group(tmp_path)
    text = (CASES_DIR / "footing.toml").read_text().replace('file = "meshes/footing.msh"', f'file = "{mesh}"')
    if not overrides:
        text = text.replace('set = "footing"\nplaten = "y"', 'set = "inner"\nplaten = "y"')
    path = tmp_path / "case.toml"
    path.write_text(text)
    out = tmp_path / "run"
    with pytest.raises(CaseError, match=re.escape(message)) as error:
        run_case(load_case(path, overrides=overrides), out)
    assert "\n" not in str(error.value) and not out.exists() and not Path(f"{out}.partial").exists()


def test_a_loaded_set_that_does_not_exist_writes_nothing(tmp_path):
    out = tmp_path / "run"
    case = load_case("retaining-wall", preset="quick")
    text = Path(case.source).read_text().replace('set = "wall"\nplaten', 'set = "walls"\nplaten')
    path = tmp_path / "wall.toml"
    path.write_text(text.replace('file = "meshes/', f'file = "{CASES_DIR}/meshes/'))
    with pytest.raises(CaseError, match=re.escape("boundary set 'walls' is not in the mesh")):
        run_case(load_case(path), out)
    assert not out.exists() and not Path(f"{out}.partial").exists()


def test_the_list_shows_both_cases():
    result = cli("list")
    assert result.returncode == 0, result.stderr
    names = {line.split()[0] for line in result.stdout.splitlines() if line.strip()}
    assert {"footing", "retaining-wall"} <= names


#: A tiny real run: 1 step to 0.5 % of B (H), the direct DEM to 2 % in 4 records (about 25 s of CPU each).
TINY = ("loading.n_steps=1", "pool.kind='inprocess'", "direct.axial_strain=0.02", "direct.n_records=4")


@pytest.mark.needs_yade
@pytest.mark.parametrize(
    "name, displacement",
    [pytest.param("footing", -0.0005, marks=pytest.mark.slow), ("retaining-wall", 0.001)],  # 108 and 75 points
)
def test_a_tiny_real_run_draws_the_load_curve_beside_its_closed_form(tmp_path, name, displacement):
    case = load_case(name, preset="quick", overrides=[*TINY, f"loading.displacement={displacement}"])
    assert case.rev_spec.n_discs <= 100
    out = run_case(case, tmp_path / name)
    from cases.figures import read_folder_run

    run = read_folder_run(out)
    assert run.status == "complete"
    curve = bvp.load_curve(case, run, build.make_mesh(case))
    assert curve.pressure[0] == pytest.approx(1.0, abs=1e-9)  # the consolidated state under the surcharge
    assert curve.displacement[-1] == pytest.approx(abs(displacement) / case.loading.reference_length)
    assert curve.pressure[-1] > curve.pressure[0]  # pushed into the soil, it carries more
    found = bvp.limits(case.loading.kind, curve, out / "direct.h5", case.sigma0)
    closed = references.bearing_capacity_factor if name == "footing" else references.passive_coefficient
    for limit in found:
        assert limit.value == pytest.approx(closed(math.asin(limit.stress_ratio / 2)))
        assert limit.ratio == pytest.approx(curve.peak()[0] / limit.value)
    figure = out / ("load-settlement.png" if name == "footing" else "wall-pressure.png")
    assert figure.is_file() and (out / "fields.png").is_file()
    log = (out / "run.log").read_text()
    for limit in found:
        assert f"measured peak / closed form = {limit.ratio:.3f}" in log
    # `cases compare` of two such folders: their load curves beside the closed form, not an element test's figure.
    twin = shutil.copytree(out, tmp_path / "twin")
    assert main(["compare", str(out), str(twin), "--out", str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "cmp" / f"compare-{figure.name}").is_file() and (
        tmp_path / "cmp" / "compare-fields.png"
    ).is_file()
    assert not (tmp_path / "cmp" / "fig3-drained.png").exists()
