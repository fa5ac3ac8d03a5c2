"""Bad input of every entry point: one line naming the field and what is expected, exit status
2, and no file changed or created (a snapshot of the tree before and after). In-process through
cases.cli.main; nothing here reaches YADE."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest

from cases.cli import main
from tests.cases.helpers import ROOT

CASE = (ROOT / "cases" / "oedometer.toml").read_text()


def _files(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` with its name (to write the inputs a bad case needs)."""
    files = {
        "bad-utf8.toml": b'name = "x\xff"\n',
        "not-toml.toml": b"name = [\n",
        "no-set.toml": CASE.replace("[loading]", '[[boundary]]\nfix = "x"\n\n[loading]', 1).encode(),
        "dotted-name.toml": re.sub(r"^name = .*$", 'name = "../evil"', CASE, count=1, flags=re.M).encode(),
        "slash-name.toml": re.sub(r"^name = .*$", 'name = "a/b"', CASE, count=1, flags=re.M).encode(),
        "two-kinds.toml": CASE.replace(
            "[loading]", '[[boundary]]\nset = "top"\nfix = "x"\npressure = 1.0\n\n[loading]', 1
        ).encode(),
        "unknown-set.toml": CASE.replace(
            "[loading]", '[[boundary]]\nset = "middle"\nfix = "x"\n\n[loading]', 1
        ).encode(),
        "bad-base.toml": b'base = "nowhere.toml"\nname = "x"\n',
        "table-utf8.table": b'case\n"oedometer"\xff\n',
        "table-columns.table": b'case preset\n"oedometer"\n',
        "table-literal.table": b"case\noedometer\n",
        "table-empty.table": b"",
        "table-key.table": b'case rev.n_dics\n"oedometer" 100\n',
        "mesh-utf8.msh": b"\xff\xfe\x00",
    }
    for name, data in files.items():
        (folder / name).write_bytes(data)
    _write_meshes(folder)
    return files


def _write_meshes(folder: Path) -> None:
    """Meshes a case cannot use: a T6 triangle whose mid-side node lies off its edge, tetrahedra, lines only."""
    import meshio

    t6 = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, -0.25, 0], [0.5, 0.5, 0], [0, 0.5, 0]]
    meshio.write(folder / "t6-off-edge.msh", meshio.Mesh(t6, [("triangle6", [[0, 1, 2, 3, 4, 5]])]), "gmsh22")
    tet = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0]]
    meshio.write(folder / "tetra.msh", meshio.Mesh(tet, [("tetra", [[0, 1, 2, 3]])]), "gmsh22")
    meshio.write(folder / "lines.msh", meshio.Mesh(t6[:2], [("line", [[0, 1]])]), "gmsh22")


def _bad(inputs: Path, out: Path) -> list[tuple[list[str], str]]:
    i, o = str(inputs), str(out)
    run = ["run", "oedometer", "--out", o]
    return [
        (["run", "triaxial", "--out", o], "unknown case 'triaxial'"),
        ([*run, "--set", "rev.n_dics=100"], "unknown key rev.n_dics"),
        ([*run, "--set", "loading.n_steps=two"], "loading.n_steps = 'two'"),
        ([*run, "--set", "loading.n_steps=0"], "loading.n_steps"),
        ([*run, "--set", "loading.axial_strain=-0.01"], "axial_strain"),
        ([*run, "--set", "rev.friction=-1"], "friction"),
        ([*run, "--set", "rev.n_discs=0"], "n_discs"),
        ([*run, "--set", "rev.kappa=nan"], "kappa"),
        ([*run, "--set", "rev.quasi_static.steps_per_strain=0"], "steps_per_strain"),
        ([*run, "--set", 'tangent.kind="broyden"'], "tangent.kind"),
        ([*run, "--set", "tangent.delta=0"], "tangent.delta"),
        ([*run, "--set", "tangent.max_increment=0.01"], "renamed tangent.max_dF"),
        ([*run, "--set", "output.xdmf=true"], "output.xdmf"),
        ([*run, "--set", 'solver.criterion="sometimes"'], "criterion"),
        ([*run, "--set", "solver.max_iterations=0"], "max_iterations"),
        ([*run, "--set", "solver.trust_radius=-1"], "trust_radius"),
        ([*run, "--set", 'solver.line_search_rule="armijo"'], "line_search_rule"),
        ([*run, "--set", "solver.stepping.cut_factor=2"], "cut_factor"),
        ([*run, "--set", 'pool.kind="cloud"'], "pool.kind"),
        ([*run, "--set", 'mesh.element="T4"'], "mesh.element"),
        ([*run, "--set", "mesh.nx=0"], "mesh.nx"),
        ([*run, "--set", 'mesh.file="/nonexistent.msh"'], "no such file"),
        ([*run, "--set", f'mesh.file="{i}/mesh-utf8.msh"'], "meshio cannot read"),
        ([*run, "--set", 'direct.path="triaxial"'], "direct.path"),
        ([*run, "--set", "novalue"], "override 'novalue'"),
        ([*run, "--preset", "slow"], "unknown preset 'slow'"),
        ([*run, "--resume"], "no interrupted run"),
        ([*run, "--workers", "0"], "--workers 0"),
        ([*run, "--workers", "1000"], "--workers 1000"),
        (["run", "oedometer", "--out", ""], "--out '.'"),
        (["run", "oedometer", "--out", "/proc/no-such/run"], "cannot create"),
        (["run", "biaxial-drained-rough", "--set", 'direct.path="none"', "--direct-dem", "--out", o], "no direct-DEM"),
        (["run", f"{i}/bad-utf8.toml", "--out", o], "not UTF-8"),
        (["run", f"{i}/not-toml.toml", "--out", o], "not valid TOML"),
        (["run", f"{i}/no-set.toml", "--out", o], "lacks set"),
        (["run", f"{i}/dotted-name.toml", "--out", o], "name = '../evil'"),
        (["run", f"{i}/slash-name.toml", "--out", o], "name = 'a/b'"),
        (["run", f"{i}/two-kinds.toml", "--out", o], "give exactly one of"),
        (["run", f"{i}/unknown-set.toml", "--out", o], "middle"),
        (["run", f"{i}/bad-base.toml", "--out", o], "nowhere.toml"),
        (["run", f"{i}/missing.toml", "--out", o], "missing.toml"),
        (["batch", f"{i}/table-utf8.table", "--out", o], "not UTF-8"),
        (["batch", f"{i}/table-columns.table", "--out", o], "1 values for 2 columns"),
        (["batch", f"{i}/table-literal.table", "--out", o], "expected a Python literal"),
        (["batch", f"{i}/table-empty.table", "--out", o], "empty"),
        (["batch", f"{i}/table-key.table", "--out", o], "rev.n_dics"),
        (["plot", o], "not a run folder"),
        ([*run, "--direct-dem", "--no-direct"], "--direct-dem with --no-direct"),
        ([*run, "--direct-dem", "--material", "elastic"], "--direct-dem with material.kind = 'elastic'"),
        ([*run, "--force", "--resume"], "--force with --resume"),
        ([*run, "--material", "elastic", "--pool", "mpi"], "--pool mpi with material.kind = 'elastic'"),
        (["run", "oedometer", "--out", i, "--force"], "is not a run folder"),
        ([*run, "--set", 'material.kind="fem"'], "material.kind = 'fem'"),
        ([*run, "--set", "material.bulk_modulus=-1"], "material.bulk_modulus"),
        ([*run, "--set", f'mesh.file="{i}/t6-off-edge.msh"'], "mid-side node off its edge"),
        ([*run, "--set", f'mesh.file="{i}/tetra.msh"'], "unsupported cell types ['tetra']"),
        ([*run, "--set", f'mesh.file="{i}/lines.msh"'], "expected one element type, found none"),
    ]


def _snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.rglob("*") if p.is_file()
    } | {str(p.relative_to(folder)): "dir" for p in folder.rglob("*") if p.is_dir()}


def test_at_least_forty_bad_inputs_are_covered(tmp_path):
    assert len(_bad(tmp_path, tmp_path / "out")) >= 40


@pytest.mark.parametrize("index", range(57))
def test_bad_input_is_one_line_status_2_and_changes_nothing(tmp_path, capsys, index):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    _files(inputs)
    args, message = _bad(inputs, tmp_path / "out")[index]
    before = _snapshot(tmp_path)
    status = main(args)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("cases: ")]
    assert status == 2, (args, err[-1500:])
    assert len(lines) == 1 and message in lines[0], (args, err[-1500:])
    assert _snapshot(tmp_path) == before, f"{args} changed files"
