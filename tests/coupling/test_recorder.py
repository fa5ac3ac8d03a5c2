"""The run recorder and the run file without YADE: a hyperelastic Checkpointable material stands in for
the REVs (these tests check the bookkeeping of run.h5, not the coupling: test_run.py runs it with YADE).

The material is deterministic, so a resumed run must give back every row bitwise.
"""

from __future__ import annotations

import numpy as np
import pytest

from coupling.protocol import CallStats, MaterialStats
from coupling.recorder import Checkpointable, format_duration
from coupling.run import run_two_scale
from coupling.runfile import read_run
from fem.boundary import Dirichlet, Pressure
from fem.errors import ConvergenceError
from fem.materials import NeoHookean
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping

SIGMA0 = 0.01


class ElasticPoints:
    """A Neo-Hookean material with what a RunRecorder asks of a material (Checkpointable): its committed
    F as the "state", one 'run' per point and evaluation (point g on 'worker' g mod 2), and a planted
    failure at the first evaluation after ``fail_after`` commits."""

    def __init__(self, n_gauss_points: int, fail_after: int | None = None):
        self.inner = NeoHookean(1.0, 2.0)
        self.n_gauss_points = n_gauss_points
        self.committed_F = np.tile(np.eye(2), (n_gauss_points, 1, 1))
        self.void_ratio = np.full(n_gauss_points, 0.2)
        self.stats = MaterialStats(per_worker=[CallStats(), CallStats()])
        self._trial_F, self._fail_after, self._commits = None, fail_after, 0

    def evaluate(self, F, tangent=True):
        if self._commits == self._fail_after:
            raise RuntimeError("planted failure")
        for g in range(self.n_gauss_points):
            self.stats.per_worker[g % 2].runs += 1
        self.stats.total.runs += self.n_gauss_points
        self._trial_F = np.array(F, dtype=float)
        P, A = self.inner.evaluate(F, tangent)
        return P - SIGMA0 * np.swapaxes(np.linalg.inv(F), 1, 2) * np.linalg.det(F)[:, None, None], A

    def commit(self):
        self.committed_F = self._trial_F
        self._commits += 1
        self.void_ratio = self.void_ratio + 0.001

    def revert(self):
        self._trial_F = None

    def export_states(self):
        keys = {g: f"gp{g}" for g in range(self.n_gauss_points)}
        return keys, {f"gp{g}": self.committed_F[g].tobytes() for g in range(self.n_gauss_points)}

    def tangent_memory(self):
        return {}


def _problem(material):
    mesh = rectangle(1.0, 1.0, 1, 1, element="Q8")
    conditions = (
        Dirichlet("right", 0, 0.0),
        Dirichlet("bottom", 1, 0.0),
        Dirichlet("top", 1, -0.05),
        Pressure("left", initial=SIGMA0),
    )
    return Problem(mesh, material, conditions, initial_stress=-SIGMA0 * np.eye(2))


NEWTON = NewtonSettings(residual_tolerance=1e-10)


def _run(out, stepping, *, resume=False, material=None, checkpoint_every=2):
    material = material or ElasticPoints(4)
    if resume:
        checkpoint = read_run(out / "run.h5").checkpoint
        material.committed_F = checkpoint.committed_F.copy()
    return run_two_scale(
        _problem(material), stepping, NEWTON, out, checkpoint_every=checkpoint_every, resume=resume, config={"k": 1}
    )


def test_the_stand_in_is_checkpointable():
    assert isinstance(ElasticPoints(4), Checkpointable)
    assert not isinstance(NeoHookean(1.0, 2.0), Checkpointable)


def test_rows_progress_and_checkpoints(tmp_path, caplog):
    caplog.set_level("INFO", logger="coupling.run")
    output = _run(tmp_path, Stepping(n_steps=3))
    data = read_run(output.path)
    assert data.status == "complete" and data.n_records == 4
    assert data.column("step").tolist() == [0, 1, 2, 3]
    assert np.array_equal(data.column("mean_cauchy")[0], -SIGMA0 * np.eye(2))
    runs = data.column("rev_runs")
    assert runs[0] == 0 and runs[1:].min() > 0 and runs.sum() == output.material_stats["total"]["runs"]
    assert np.array_equal(data.column("worker_runs").sum(axis=1), runs) and data.column("worker_runs").shape == (4, 2)
    # One row per record like every column; the reference record has no solve, so no force.
    assert data.boundary_forces and all(len(rows) == 4 for rows in data.boundary_forces.values())
    assert all(
        np.isnan(data.forces(name)[0]).all() and np.isfinite(data.forces(name)[1:]).all()
        for name in data.boundary_forces
    )
    assert data.checkpoint.step == 3 and data.checkpoint.keys[0] == "gp0"
    assert np.array_equal(data.checkpoint.committed_F, data.F[-1])
    # Every step's work, and no stabilised step (fem.NewtonSettings.stabilisation is off).
    work = data.column("work")
    assert work[0] == 0.0 and np.all(np.isfinite(work)) and np.all(work[1:] != 0.0)
    assert data.column("stabilising").tolist() == [0.0] * 4 and data.column("stabilising_work").tolist() == [0.0] * 4
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("step ")]
    assert len(lines) == 3 and all("ETA" in line and "split" in line for line in lines), lines
    assert lines[-1].endswith("ETA 0s")


def test_resume_gives_back_every_row_bitwise(tmp_path):
    full = _run(tmp_path / "full", Stepping(n_steps=4)).data
    with pytest.raises(RuntimeError, match="planted failure"):  # killed in step 4: rows to step 3, checkpoint 2
        _run(tmp_path / "cut", Stepping(n_steps=4), material=ElasticPoints(4, fail_after=3))
    cut = read_run(tmp_path / "cut" / "run.h5")
    assert (cut.n_records, cut.checkpoint.step, cut.status) == (4, 2, "failed")
    resumed = _run(tmp_path / "cut", Stepping(n_steps=4), resume=True).data
    assert resumed.column("step").tolist() == [0, 1, 2, 3, 4]
    for name in ("load_factor", "iterations", "residual", "mean_cauchy"):
        assert np.array_equal(resumed.column(name), full.column(name), equal_nan=True), name
    for name in full.boundary_forces:
        assert np.array_equal(resumed.forces(name), full.forces(name), equal_nan=True), name
    for name in ("u", "F", "P", "cauchy"):
        assert np.array_equal(resumed.field(name), full.field(name)), name
    assert np.array_equal(read_run(tmp_path / "cut" / "run.h5").u, full.u)


def test_a_failed_solve_keeps_its_rows_and_says_why(tmp_path):
    with pytest.raises(RuntimeError, match="planted failure"):
        _run(tmp_path, Stepping(n_steps=4), material=ElasticPoints(4, fail_after=1))
    data = read_run(tmp_path / "run.h5")
    assert data.status == "failed" and data.message == "RuntimeError: planted failure"
    # Step 1 is checkpointed whatever checkpoint_every says: an early failure leaves a resumable point.
    assert data.n_records == 2 and data.checkpoint.step == 1


def test_a_step_that_cannot_converge_is_stopped(tmp_path):
    impossible = NewtonSettings(residual_tolerance=1e-30, max_iterations=1)
    with pytest.raises(ConvergenceError):
        run_two_scale(_problem(ElasticPoints(4)), Stepping(n_steps=2, min_increment=0.5), impossible, tmp_path)
    data = read_run(tmp_path / "run.h5")
    assert data.status == "stopped" and "min_increment" in data.message
    assert data.column("step").tolist() == [0] and data.checkpoint is None


def test_durations_read_well():
    assert [format_duration(s) for s in (9.4, 245, 7620, float("inf"))] == ["9s", "4m05s", "2h07m", "?"]


def test_rows_of_another_width_and_a_new_column_are_written(tmp_path):
    """A run resumed with more workers (worker_runs one entry wider) and by a version recording a new
    column (older rows: NaN) still writes and reads back."""
    from coupling.runfile import RunData, write_run

    data = RunData(config={}, nodes=np.zeros((1, 2)), elements=np.zeros((1, 1), dtype=int), element_type="Q4")
    data.append({"step": 0, "worker_runs": np.array([3])}, {}, {})
    data.append({"step": 1, "worker_runs": np.array([2, 5]), "residual_floor": 1e-3}, {}, {})
    write_run(tmp_path / "run.h5", data)
    back = read_run(tmp_path / "run.h5")
    assert back.column("worker_runs").tolist() == [[3, 0], [2, 5]]
    floors = back.column("residual_floor")
    assert np.isnan(floors[0]) and floors[1] == 1e-3
