"""Run folders that stand alone and say what happened, through the real command line with the elastic
check (``--material elastic``: fem's law in place of the REVs, so no YADE; the folder, the recorder and
the figures are those of a FEM x DEM run).

A folder draws without its case and mesh files; its config.toml names the mesh copy beside it; a run
that stops exits 3 and says so in STOPPED; a finished folder is replaced only with --force; a full disk
and a second Ctrl-C each end with one line; run.h5 records its provenance; history.csv and run.h5's
columns have one row per record (older files read back aligned).
"""

from __future__ import annotations

import csv
import errno
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

import cases.runner
import coupling.runfile
from cases.build import make_mesh
from cases.cli import main
from cases.config import load_case
from cases.run_folder import STOPPED
from coupling.runfile import read_run
from tests.cases.helpers import ROOT, signalled_cases

# The elastic check in three steps, one a milestone (not sized by the preset's target_dF).
ELASTIC = ("--material", "elastic", "--set", "loading.n_steps=3", "--set", "solver.stepping.target_dF=1.0")


def _case_with_mesh(folder: Path) -> Path:
    """The shipped gmsh example (block.toml and block.msh) copied into ``folder``; returns the case file."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("block.toml", "block.msh"):
        shutil.copyfile(ROOT / "docs" / "user-guide" / "examples" / name, folder / name)
    return folder / "block.toml"


def _one_line(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("cases: ")]


def test_a_folder_draws_and_reloads_without_its_case_and_mesh_files(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the relative mesh path resolves against the case file, not the cwd
    case_file = _case_with_mesh(tmp_path / "mine")
    out = tmp_path / "runs" / "block"
    assert main(["run", str(case_file), "--out", str(out), *ELASTIC]) == 0
    assert (out / "block.msh").read_bytes() == (tmp_path / "mine" / "block.msh").read_bytes()
    reloaded = load_case(out / "config.toml")  # the folder's case names the copy beside it
    assert reloaded.mesh.file == "block.msh"
    assert np.array_equal(make_mesh(reloaded).nodes, make_mesh(load_case(case_file)).nodes)
    shutil.rmtree(tmp_path / "mine")
    (out / "block.msh").unlink()  # the figures read the mesh, with its sets, from run.h5
    moved = tmp_path / "elsewhere"
    out.rename(moved)
    for png in moved.glob("*.png"):
        png.unlink()
    capsys.readouterr()
    assert main(["plot", str(moved)]) == 0
    printed = capsys.readouterr().out
    assert {"fig3-drained.png", "fields.png"} <= {p.name for p in moved.glob("*.png")}, printed
    run = read_run(moved / "run.h5", checkpoint=False)
    assert {"left", "right", "top", "bottom"} <= set(run.node_sets) and set(run.edge_sets) >= {"left", "right"}


def test_a_stopped_run_exits_3_and_its_folder_says_so(tmp_path, capsys):
    out = tmp_path / "stopped"
    # One Newton iteration cannot converge a step, and no cut is allowed: the run stops at step 0.
    args = ["run", "oedometer", "--out", str(out), *ELASTIC, "--set", "solver.max_iterations=1"]
    status = main([*args, "--set", "solver.stepping.min_increment=0.3"])
    err = capsys.readouterr().err
    assert status == 3, err[-2000:]
    lines = _one_line(err)
    assert len(lines) == 1 and lines[0].startswith("cases: run stopped: the run stopped after step 0"), lines
    assert str(out / STOPPED) in lines[0]
    assert out.is_dir() and not (tmp_path / "stopped.partial").exists()
    assert "stopped after step 0" in (out / STOPPED).read_text()
    assert read_run(out / "run.h5", checkpoint=False).status == "stopped"


def test_a_finished_folder_is_replaced_only_with_force(tmp_path, capsys):
    out = tmp_path / "done"
    assert main(["run", "oedometer", "--out", str(out), *ELASTIC]) == 0
    first = (out / "run.h5").read_bytes()
    capsys.readouterr()
    assert main(["run", "oedometer", "--out", str(out), *ELASTIC]) == 2
    lines = _one_line(capsys.readouterr().err)
    assert len(lines) == 1 and "holds a finished run: replace it with --force" in lines[0], lines
    assert (out / "run.h5").read_bytes() == first and not (tmp_path / "done.partial").exists()
    assert main(["run", "oedometer", "--out", str(out), *ELASTIC, "--set", "loading.n_steps=2", "--force"]) == 0
    assert read_run(out / "run.h5", checkpoint=False).n_records == 3


def test_run_h5_records_its_provenance_and_history_csv_its_rows(tmp_path):
    out = tmp_path / "prov"
    assert main(["run", "oedometer", "--out", str(out), *ELASTIC]) == 0
    run = read_run(out / "run.h5", checkpoint=False)
    made = run.provenance
    assert {"commit", "version", "yade", "numpy", "scipy", "command", "host", "started"} <= set(made)
    assert made["numpy"] == np.__version__ and made["yade"] == "not used" and made["commit"] != ""
    assert "--material elastic" in made["command"] or "pytest" in made["command"]
    assert made["started"].startswith(time.strftime("%Y-", time.gmtime()))
    with open(out / "history.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == run.n_records == 4
    forces = run.forces("top")
    assert forces.shape == (4, 2) and np.isnan(forces[0]).all() and np.isfinite(forces[1:]).all()
    assert rows[0]["force_top_y"] == "" and float(rows[3]["force_top_y"]) == forces[3, 1]
    assert [float(r["load_factor"]) for r in rows] == run.column("load_factor").tolist()
    assert float(rows[2]["mean_cauchy_yy"]) == run.column("mean_cauchy")[2, 1, 1]


def test_an_older_file_with_one_force_row_fewer_reads_back_aligned(tmp_path):
    out = tmp_path / "old"
    assert main(["run", "oedometer", "--out", str(out), *ELASTIC]) == 0
    new = read_run(out / "run.h5", checkpoint=False)
    with h5py.File(out / "run.h5", "a") as h5:  # the layout before: forces from record 1, n - 1 rows
        for name in list(h5["history/boundary_forces"]):
            rows = h5[f"history/boundary_forces/{name}"][1:]
            del h5[f"history/boundary_forces/{name}"]
            h5[f"history/boundary_forces/{name}"] = rows
    old = read_run(out / "run.h5", checkpoint=False)
    for name in new.boundary_forces:
        assert old.forces(name).shape == (old.n_records, 2)
        assert np.array_equal(old.forces(name), new.forces(name), equal_nan=True), name


def test_a_full_disk_is_one_line_naming_the_file(tmp_path, capsys, monkeypatch):
    """No space left at the third write of run.h5: one line naming it, exit 1, the last good file kept."""
    real_open, writes = open, []

    def full_after_two(path, mode="r", *args, **kwargs):
        if "w" in mode and Path(path).name.startswith(".run.h5"):
            writes.append(path)
            if len(writes) > 2:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr(coupling.runfile, "open", full_after_two, raising=False)
    out = tmp_path / "full"
    status = main(["run", "oedometer", "--out", str(out), *ELASTIC])
    err = capsys.readouterr().err
    lines = _one_line(err)
    assert status == 1 and "Traceback" not in err, err[-2000:]
    assert len(lines) == 1 and "No space left on device" in lines[0], lines
    assert str(tmp_path / "full.partial" / "run.h5") in lines[0]
    stage = tmp_path / "full.partial"
    assert read_run(stage / "run.h5", checkpoint=False).n_records == 3  # the reference state and 2 steps
    assert not list(stage.glob(".*.tmp")) and not out.exists()


def test_the_elastic_check_loads_no_yade(tmp_path):
    # In a process of its own: the test session has loaded YADE for other tests.
    code = (
        "import sys; from cases.cli import main; "
        f"status = main(['run', 'oedometer', '--out', {str(tmp_path / 'e')!r}, *{ELASTIC!r}]); "
        "print(status, [n for n in sys.modules if n == 'yade' or n.startswith(('yade.', 'libyade'))])"
    )
    probe = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert probe.returncode == 0, probe.stderr[-2000:]
    assert probe.stdout.strip().splitlines()[-1] == "0 []"


def test_a_second_ctrl_c_stops_at_once_with_one_line(tmp_path):
    out = tmp_path / "ctrl-c"
    args = ["run", "oedometer", "--out", str(out), "--material", "elastic"]
    args += ["--set", "loading.n_steps=4000", "--set", "mesh.nx=24", "--set", "mesh.ny=24"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    process = signalled_cases(*args, env=env)
    seen = ""
    for line in process.stderr:  # wait for the run to be stepping
        seen += line
        if "coupling.run: step 3 " in line:
            break
    process.send_signal(signal.SIGINT)
    for line in process.stderr:  # the first asks for a stop after the current step ...
        seen += line
        if "stopping after the current step" in line:
            break
    process.send_signal(signal.SIGINT)  # ... the second stops at once
    rest = process.stderr.read()
    status = process.wait(timeout=120)
    assert status == 130, (seen + rest)[-3000:]
    assert "Traceback" not in rest, rest[-3000:]
    lines = _one_line(rest)
    # At once, or (when the step in progress ended before the second signal) after that step.
    assert len(lines) == 1 and lines[0].startswith("cases: interrupted "), rest[-3000:]
    assert (tmp_path / "ctrl-c.partial" / "run.h5").is_file() and not out.exists()


def test_an_interrupt_in_the_middle_of_a_step_is_one_line(tmp_path, capsys, monkeypatch):
    """What the second Ctrl-C raises inside a step (KeyboardInterrupt, coupling.run.stop_on_signals)."""

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cases.runner, "run_case", interrupted)
    assert main(["run", "oedometer", "--out", str(tmp_path / "k"), *ELASTIC]) == 130
    lines = _one_line(capsys.readouterr().err)
    assert lines == [f"cases: interrupted at once: {tmp_path / 'k.partial'} keeps the last checkpoint (--resume)"]


def test_too_little_room_for_the_paraview_file_is_one_line_and_resumes(tmp_path, capsys, monkeypatch):
    """fields.h5 (meshio's HDF5) cannot fail cleanly on a full disk: the run checks the room first, stops
    with one line naming it, and --resume finishes the folder once there is room."""
    real = shutil.disk_usage

    def no_room(path):
        usage = real(path)
        return usage._replace(free=1000) if str(path).endswith(".partial") else usage

    monkeypatch.setattr(cases.runner.shutil, "disk_usage", no_room)
    out = tmp_path / "room"
    assert main(["run", "oedometer", "--out", str(out), *ELASTIC]) == 1
    lines = _one_line(capsys.readouterr().err)
    assert len(lines) == 1 and "fields.h5: not enough room on its disk" in lines[0], lines
    monkeypatch.setattr(cases.runner.shutil, "disk_usage", real)
    assert main(["run", "oedometer", "--out", str(out), *ELASTIC, "--resume"]) == 0
    assert (out / "fields.xdmf").is_file() and read_run(out / "run.h5", checkpoint=False).n_records == 4
