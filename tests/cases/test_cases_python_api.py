"""The Python API (cases.api) and its example script, docs/user-guide/examples/run_from_python.py.

The elastic check needs no YADE; the example script runs a real (tiny) FEM x DEM: one Q8 element,
64-disc REVs, 2 steps."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from cases import api
from cases.errors import CaseError
from tests.cases.helpers import ROOT

# The elastic check in three steps, one a milestone (not sized by the preset's target_dF).
ELASTIC = ['material.kind="elastic"', "loading.n_steps=3", "solver.stepping.target_dF=1.0"]


def test_a_run_calls_back_after_every_step_and_reads_back(tmp_path):
    seen = []
    folder = api.run(api.load_case("oedometer", overrides=ELASTIC), tmp_path / "e", progress=seen.append)
    assert [p.step for p in seen] == [1, 2, 3] and seen[-1].load_factor == pytest.approx(1.0)
    assert all(p.elapsed >= 0 and p.iterations >= 1 for p in seen) and seen[-1].remaining == 0
    assert folder.status == "complete" and folder.stopped is None and folder.run.n_records == 4
    assert folder.provenance["yade"] == "not used"
    assert folder.mesh().n_gauss_points == folder.run.F.shape[1]
    history = folder.history()
    assert np.array_equal(history["load_factor"], folder.run.column("load_factor"))
    assert len(history["force_top_y"]) == 4
    assert folder.curves()["fem"].syy.shape == (4,)


def test_a_stopped_run_returns_its_folder(tmp_path):
    overrides = [*ELASTIC, "solver.max_iterations=1", "solver.stepping.min_increment=0.3"]
    folder = api.run(api.load_case("oedometer", overrides=overrides), tmp_path / "s")
    assert folder.status == "stopped" and folder.stopped.startswith("the run stopped after step 0")


def test_a_case_from_a_table(tmp_path):
    shipped = api.load_case("oedometer")
    (tmp_path / "shared.toml").write_text("[rev]\nn_discs = 60\n")
    table = {"base": "shared.toml", "name": "from-a-table", "mesh": {"nx": 1, "ny": 1}}
    table["boundary"] = [{"set": "bottom", "fix": "y"}, {"set": "top", "platen": "y"}]
    table["boundary"] += [{"set": "right", "periodic": "left"}]
    case = api.case_from_table(table, folder=tmp_path)
    assert case.name == "from-a-table" and case.mesh.nx == 1 and case.rev_spec.n_discs == 60
    assert case.newton == shipped.newton and case.solver_preset == "dem"
    with pytest.raises(CaseError, match=r"nowhere\.toml"):
        api.case_from_table({**table, "base": "nowhere.toml"})
    with pytest.raises(CaseError, match="not a run folder"):
        api.read_folder(tmp_path)


@pytest.mark.needs_yade
def test_the_example_script_runs(tmp_path):
    script = ROOT / "docs" / "user-guide" / "examples" / "run_from_python.py"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "out")],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    assert lines[0] == "elastic check: complete, 2 steps", lines
    assert [line.split(":")[0] for line in lines[1:3]] == ["step 1", "step 2"], lines
    assert lines[3].startswith("status complete"), lines
    folder = api.read_folder(tmp_path / "out" / "dem")
    assert folder.run.column("rev_runs")[1:].min() > 0 and folder.provenance["yade"] not in ("", "not used")
