"""The micro fields of a tiny real run (50-disc REVs, one Q8 element, 2 steps, in-process pool): in run.h5 at
every Gauss point and record, in fields.xdmf as element averages and in gauss.xdmf at the Gauss points (read
back through meshio); ``cases plot RUN --gauss-point N`` draws that point's force chains, and refuses a bad N
or a run without REV states in one line."""

from __future__ import annotations

import h5py
import meshio
import numpy as np
import pytest

from cases.cli import main
from cases.gauss_points import gauss_positions
from coupling.runfile import MICRO_FIELDS, read_run
from fem.mesh import gauss_points, rectangle
from tests.cases.helpers import tiny_run

SCALARS = ("void_ratio", "coordination", "fabric_anisotropy", "fabric_direction", "rotation", "sliding_fraction")


@pytest.fixture(scope="module")
def folder(tmp_path_factory, cache_dir):
    return tiny_run(tmp_path_factory.mktemp("micro") / "tiny", cache_dir, n_steps=2, axial_strain=0.002)


def _last_step(path):
    """The last time step of an XDMF time series: its points, cells and data."""
    with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
        points, cells = reader.read_points_cells()
        for k in range(reader.num_steps):
            _, point_data, cell_data = reader.read_data(k)
    return points, cells, point_data, cell_data, reader.num_steps


def test_run_h5_holds_every_micro_field_at_every_gauss_point_and_record(folder):
    run = read_run(folder / "run.h5", checkpoint=False)
    n_gp = run.F.shape[1]
    fields = run.micro_fields()
    assert set(fields) == set(MICRO_FIELDS)
    for name in SCALARS:
        assert fields[name].shape == (3, n_gp), name
        assert np.all(np.isnan(fields[name][0])) and np.all(np.isfinite(fields[name][1:])), name
    fabric = fields["fabric"][1:]
    assert fabric.shape == (2, n_gp, 2, 2)
    np.testing.assert_allclose(np.trace(fabric, axis1=2, axis2=3), 1.0, rtol=1e-12)
    # A dense 2D packing: between the isostatic 3 and the hexagonal 6, some contacts at the Coulomb limit.
    assert np.all((fields["coordination"][1:] > 3) & (fields["coordination"][1:] < 6))
    assert np.all((fields["sliding_fraction"][1:] >= 0) & (fields["sliding_fraction"][1:] < 1))
    # Loaded axially, the void ratio moves and the discs turn.
    assert np.all(fields["void_ratio"][2] != fields["void_ratio"][1]) and np.all(fields["rotation"][1:] != 0)
    with h5py.File(folder / "run.h5") as h5:
        assert h5["fields/coordination"].shape == (3, n_gp) and h5["fields/fabric"].shape == (3, n_gp, 2, 2)


def test_fields_xdmf_has_the_micro_fields_as_element_averages(folder):
    run = read_run(folder / "run.h5", checkpoint=False)
    _, cells, _, cell_data, n_steps = _last_step(folder / "fields.xdmf")
    assert n_steps == 3 and cells[0].type == "quad8"
    for name in ("void_ratio", "coordination", "rotation", "sliding_fraction"):
        np.testing.assert_allclose(cell_data[name][0], [run.field(name)[-1].mean()], rtol=1e-12)
    mean_fabric = run.field("fabric")[-1].mean(axis=0)
    np.testing.assert_allclose(cell_data["fabric"][0].reshape(3, 3)[:2, :2], mean_fabric, rtol=1e-12)
    # The element's anisotropy and direction are its mean fabric's, not means of the points' values.
    values, vectors = np.linalg.eigh(mean_fabric)
    assert cell_data["fabric_anisotropy"][0][0] == pytest.approx(2 * (values[1] - values[0]), rel=1e-10)
    direction = np.radians(cell_data["fabric_direction"][0][0])
    assert abs(np.array([np.cos(direction), np.sin(direction)]) @ vectors[:, 1]) == pytest.approx(1.0, rel=1e-10)


def test_gauss_xdmf_has_every_micro_field_at_the_gauss_points(folder):
    run = read_run(folder / "run.h5", checkpoint=False)
    n_gp = run.F.shape[1]
    points, cells, point_data, _, n_steps = _last_step(folder / "gauss.xdmf")
    assert n_steps == 3 and cells[0].type == "vertex" and len(points) == n_gp
    # The points are fem's Gauss points of the same mesh; the displacement moves them with the elements.
    mesh = rectangle(1.0, 1.0, 1, 1, "Q8")
    np.testing.assert_allclose(points[:, :2], gauss_points(mesh), atol=1e-12)
    _, moved = gauss_positions(run.nodes, run.elements, run.element_type, run.u, n_gp)
    np.testing.assert_allclose(point_data["displacement"][:, :2], moved[-1], rtol=1e-12, atol=1e-15)
    for name in SCALARS:
        np.testing.assert_array_equal(point_data[name], run.field(name)[-1])
    fabric = point_data["fabric"].reshape(n_gp, 3, 3)
    np.testing.assert_array_equal(fabric[:, :2, :2], run.field("fabric")[-1])


def test_plot_gauss_point_draws_its_force_chains(folder, capsys, cache_dir, monkeypatch):
    monkeypatch.setenv("FEMXDEM_CACHE", str(cache_dir))
    assert main(["plot", str(folder), "--gauss-point", "3"]) == 0
    png = folder / "force-chains-gp-3.png"
    assert png.stat().st_size > 10_000 and f"figure: {png}" in capsys.readouterr().out


def test_plot_refuses_a_bad_gauss_point_and_a_run_without_states(folder, capsys, tmp_path):
    assert main(["plot", str(folder), "--gauss-point", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["cases: error: --gauss-point 4: the run has Gauss points 0 to 3"]
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "config.toml").write_bytes((folder / "config.toml").read_bytes())
    with h5py.File(folder / "run.h5") as source, h5py.File(bare / "run.h5", "w") as h5:
        for name in ("mesh", "history", "fields"):
            source.copy(source[name], h5, name)
        h5.attrs.update(source.attrs)
    assert main(["plot", str(bare), "--gauss-point", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds no checkpoint with REV states" in err[0]
    assert not list(bare.glob("*.png"))


def test_an_older_run_file_without_the_micro_fields_reads_them_as_absent(folder, tmp_path):
    old = tmp_path / "run.h5"
    old.write_bytes((folder / "run.h5").read_bytes())
    with h5py.File(old, "a") as h5:
        for name in MICRO_FIELDS:
            if name != "void_ratio":
                del h5[f"fields/{name}"]
    run = read_run(old)
    assert set(run.micro_fields()) == {"void_ratio"} and run.field("coordination") is None
    # Resumed from it, the records it lacks read NaN: every field keeps one row per record.
    new = read_run(folder / "run.h5", checkpoint=False)
    last = {name: values[-1] for name, values in new.micro_fields().items()}
    run.append({"step": 3}, {}, {"u": new.u[-1], **last})
    assert run.field("coordination").shape == (4, new.F.shape[1])
    assert np.all(np.isnan(run.field("coordination")[:3])) and np.array_equal(run.field("fabric")[3], last["fabric"])
