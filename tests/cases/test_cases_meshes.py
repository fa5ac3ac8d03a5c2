"""The shipped gmsh meshes (cases/meshes): each .msh reads as the T6 mesh of its .geo, with the physical
groups that the footing and retaining-wall cases name, and is what `make meshes` writes from the .geo."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from fem.mesh_files import read
from tests.cases.helpers import ROOT

MESHES = ROOT / "cases" / "meshes"
SETS = {
    "footing": ["axis", "bottom", "footing", "right", "surface"],
    "retaining-wall": ["bottom", "right", "surface", "wall"],
}
NAMES = sorted(path.stem for path in MESHES.glob("*.geo"))


def test_every_geo_has_its_shipped_msh():
    assert NAMES, "no .geo file in cases/meshes"
    assert sorted(path.stem for path in MESHES.glob("*.msh")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_a_shipped_mesh_reads_with_its_sets(name):
    mesh = read(MESHES / f"{name}.msh")
    assert mesh.element_type == "T6"
    assert sorted(mesh.edge_sets) == SETS[name.removesuffix("-coarse")]


@pytest.mark.skipif(shutil.which("gmsh") is None, reason="gmsh is not installed (`make meshes` installs it)")
@pytest.mark.parametrize("name", NAMES)
def test_a_shipped_mesh_is_what_its_geo_makes(name, tmp_path):
    for geo in MESHES.glob("*.geo"):  # a coarse .geo includes its full one
        shutil.copy(geo, tmp_path)
    command = ["gmsh", "-2", "-format", "msh22", f"{name}.geo", "-o", "made.msh"]
    subprocess.run(command, cwd=tmp_path, check=True, capture_output=True)
    made, shipped = read(tmp_path / "made.msh"), read(MESHES / f"{name}.msh")
    assert (made.n_elements, made.n_nodes) == (shipped.n_elements, shipped.n_nodes), "run `make meshes`"
    assert {k: len(v) for k, v in made.edge_sets.items()} == {k: len(v) for k, v in shipped.edge_sets.items()}
