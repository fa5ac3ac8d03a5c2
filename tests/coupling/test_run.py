"""fem + DemMaterial: one-element solves, the run file, checkpoints and bitwise resume."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from coupling import DemMaterial, DemSettings
from coupling.recorder import Checkpointable
from coupling.run import material_arguments, run_two_scale
from coupling.runfile import FORMAT, read_run
from fem.boundary import Dirichlet, Pressure
from fem.mesh import rectangle
from fem.solver import NewtonSettings, Problem, Stepping, solve
from tests.coupling.reproduce import assert_reproduced
from tests.coupling.tolerances import LATERAL_PRESSURE

NEWTON = NewtonSettings(
    residual_tolerance=1e-3,
    criterion="residual",
    max_iterations=8,
    predictor="tangent",
    tangent_on_demand=True,
)


def drained_problem(material, sigma0, strain=0.002):
    """Upper-left quarter of a drained biaxial test on one Q8 element (symmetry right and bottom)."""
    mesh = rectangle(1.0, 1.0, 1, 1, element="Q8")
    conditions = (
        Dirichlet("right", 0, 0.0),
        Dirichlet("bottom", 1, 0.0),
        Dirichlet("top", 1, -strain),
        Pressure("left", initial=sigma0),
    )
    return Problem(mesh, material, conditions, initial_stress=-sigma0 * np.eye(2))


def test_one_element_drained_step_converges(small_spec, rev_cache):
    mesh = rectangle(1.0, 1.0, 1, 1, element="Q8")
    with DemMaterial(small_spec, mesh.n_gauss_points, pool="inprocess", cache_dir=rev_cache) as material:
        result = solve(drained_problem(material, small_spec.sigma0), Stepping(n_steps=2), NEWTON)
    sigma0 = small_spec.sigma0
    for record in result.history:
        assert record.residuals[-1] <= 1e-3
    final = result.history[-1].mean_cauchy
    assert abs(final[0, 0] / -sigma0 - 1) < LATERAL_PRESSURE, "the lateral pressure holds sigma_xx at -sigma0"
    assert final[1, 1] < -1.5 * sigma0, "0.2 % axial compression raises the vertical stress"


def test_homogeneous_element_dedupe_quarter_of_the_runs(small_spec, rev_cache):
    mesh = rectangle(1.0, 1.0, 1, 1, element="Q8")
    gradient = np.array([[0.5e-3, 0.2e-3], [0.0, -1.0e-3]])
    conditions = tuple(
        Dirichlet(side, component, np.asarray(mesh.nodes[mesh.node_set(side)] @ gradient.T)[:, component])
        for side in ("left", "right", "bottom", "top")
        for component in (0, 1)
    )
    outcomes = {}
    for dedupe in (True, False):
        settings = DemSettings(dedupe=dedupe)
        with DemMaterial(small_spec, 4, settings, pool="inprocess", cache_dir=rev_cache) as material:
            result = solve(Problem(mesh, material, conditions), Stepping(n_steps=2), NewtonSettings())
            outcomes[dedupe] = (result.fields[-1].P, material.stats.total.runs)
    assert_reproduced("P with and without dedupe", outcomes[True][0], outcomes[False][0])
    assert outcomes[True][1] * 4 == outcomes[False][1] > 0, (outcomes[True][1], outcomes[False][1])


@pytest.fixture(scope="module")
def uninterrupted(small_spec, rev_cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    with DemMaterial(small_spec, 4, pool="inprocess", cache_dir=rev_cache) as material:
        output = run_two_scale(
            drained_problem(material, small_spec.sigma0),
            Stepping(n_steps=3),
            NEWTON,
            out,
            checkpoint_every=2,
            config={"case": "test"},
        )
    return output


def test_run_file_holds_history_fields_and_checkpoint(uninterrupted, small_spec):
    with h5py.File(uninterrupted.path) as h5:
        assert h5.attrs["status"] == "complete"
        assert h5["history/step"][()].tolist() == [0, 1, 2, 3]
        assert h5["fields/F"].shape == (4, 4, 2, 2) and h5["fields/u"].shape[0] == 4
        assert h5["history/rev_runs"][1:].min() > 0
        assert set(h5["history/boundary_forces"]) >= {"left", "right", "top", "bottom"}
        assert "checkpoint/states" in h5 and h5["checkpoint"].attrs["step"] == 3
        assert h5.attrs["format"] == FORMAT
        # row 0 is the reference state: its mean stress is the initial stress, not a placeholder
        assert np.array_equal(h5["history/mean_cauchy"][0], -small_spec.sigma0 * np.eye(2))
        assert np.array_equal(h5["fields/cauchy"][0], np.tile(-small_spec.sigma0 * np.eye(2), (4, 1, 1)))


def test_the_reader_gives_back_what_the_run_held(uninterrupted):
    written, read = uninterrupted.data, read_run(uninterrupted.path)
    assert (read.config, read.element_type, read.status, read.message) == ({"case": "test"}, "Q8", "complete", "")
    assert np.array_equal(read.nodes, written.nodes) and np.array_equal(read.elements, written.elements)
    for table in ("history", "boundary_forces", "fields"):
        assert set(getattr(read, table)) == set(getattr(written, table)), table
        for name, rows in getattr(written, table).items():
            assert np.array_equal(np.stack(getattr(read, table)[name]), np.stack(rows), equal_nan=True), name
    assert read.u.shape == (4, written.nodes.shape[0], 2) and read.P.shape == read.cauchy.shape == (4, 4, 2, 2)
    assert read.column("step").tolist() == [0, 1, 2, 3] and read.void_ratio.shape == (4, 4)
    assert read.checkpoint.keys == written.checkpoint.keys and read.checkpoint.states == written.checkpoint.states
    assert read_run(uninterrupted.path, checkpoint=False).checkpoint is None


def test_a_dem_material_is_checkpointable(small_spec, rev_cache):
    with DemMaterial(small_spec, 2, pool="inprocess", cache_dir=rev_cache) as material:
        assert isinstance(material, Checkpointable)


class _WatchingMaterial:
    """A DemMaterial that, at each commit, notes what run.h5 holds (steps, checkpoint) at that moment."""

    def __init__(self, material, path):
        self._material, self._path, self.seen = material, path, []

    def __getattr__(self, name):
        return getattr(self._material, name)

    def commit(self):
        self._material.commit()
        if self._path.is_file():
            with h5py.File(self._path) as h5:
                self.seen.append((len(h5["history/step"]), "checkpoint" in h5))


def test_run_file_is_rewritten_after_every_step(small_spec, rev_cache, tmp_path):
    with DemMaterial(small_spec, 4, pool="inprocess", cache_dir=rev_cache) as material:
        watching = _WatchingMaterial(material, tmp_path / "run.h5")
        run_two_scale(
            drained_problem(watching, small_spec.sigma0), Stepping(n_steps=3), NEWTON, tmp_path, checkpoint_every=5
        )
    # commits of steps 2 and 3 find the records up to the step before, and the checkpoint of step 1 (taken
    # whatever K says, here 5: an early failure leaves a resumable point)
    assert watching.seen == [(2, True), (3, True)], watching.seen


def test_resume_from_checkpoint_is_bitwise_identical(small_spec, rev_cache, uninterrupted, tmp_path):
    # Interrupt a run after step 2 (its checkpoint) by solving to lam = 2/3 only, then resume it.
    config = {"case": "test"}
    with DemMaterial(small_spec, 4, pool="inprocess", cache_dir=rev_cache) as material:
        run_two_scale(
            drained_problem(material, small_spec.sigma0),
            Stepping(load_factors=(1 / 3, 2 / 3)),
            NEWTON,
            tmp_path,
            checkpoint_every=2,
            config=config,
        )
    checkpoint = read_run(tmp_path / "run.h5").checkpoint
    assert checkpoint.step == 2
    with DemMaterial(
        small_spec, 4, pool="inprocess", cache_dir=rev_cache, **material_arguments(tmp_path / "run.h5")
    ) as material:
        resumed = run_two_scale(
            drained_problem(material, small_spec.sigma0),
            Stepping(n_steps=3),
            NEWTON,
            tmp_path,
            checkpoint_every=2,
            resume=True,
            config=config,
        )
    full = uninterrupted.data
    for name in ("u", "F", "P", "cauchy"):
        assert_reproduced(name, np.stack(resumed.data.fields[name]), np.stack(full.fields[name]))
    assert resumed.data.history["step"] == full.history["step"]
    for name, rows in full.boundary_forces.items():
        assert len(resumed.data.boundary_forces[name]) == len(rows) == full.n_records, name
        assert_reproduced(f"boundary force {name}", resumed.data.forces(name)[1:], full.forces(name)[1:])


def test_resume_refuses_another_configuration(small_spec, rev_cache, uninterrupted):
    from coupling.errors import CheckpointError

    with (
        DemMaterial(small_spec, 4, pool="inprocess", cache_dir=rev_cache) as material,
        pytest.raises(CheckpointError, match="another configuration"),
    ):
        run_two_scale(
            drained_problem(material, small_spec.sigma0),
            Stepping(n_steps=3),
            NEWTON,
            uninterrupted.path.parent,
            resume=True,
            config={"case": "other"},
        )


def test_progress_line_shows_runs_and_the_split_between_workers(small_spec, rev_cache, tmp_path, caplog):
    caplog.set_level("INFO", logger="coupling.run")
    with DemMaterial(small_spec, 4, pool="process", workers=2, cache_dir=rev_cache) as material:
        run_two_scale(drained_problem(material, small_spec.sigma0), Stepping(n_steps=1), NEWTON, tmp_path, config={})
        split = [w.runs for w in material.stats.per_worker]
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("step 1 ")]
    assert len(lines) == 1, caplog.text
    assert f"split {split[0]}/{split[1]}" in lines[0] and min(split) > 0, lines[0]
    assert "REV runs" in lines[0] and "ETA" in lines[0] and "Newton" in lines[0]


def test_format_1_files_read_with_the_reference_stress_in_row_0(uninterrupted, tmp_path):
    import shutil

    from coupling.errors import RunFileError

    old = shutil.copy(uninterrupted.path, tmp_path / "format1.h5")
    with h5py.File(old, "r+") as h5:
        h5.attrs["format"] = 1
        h5["history/mean_cauchy"][0] = np.nan  # what format 1 wrote
    assert np.array_equal(read_run(old).column("mean_cauchy"), uninterrupted.data.column("mean_cauchy"))
    with h5py.File(old, "r+") as h5:
        h5.attrs["format"] = 99
    with pytest.raises(RunFileError, match=r"format 99, expected one of \(1, 2\)"):
        read_run(old)
    with pytest.raises(RunFileError, match="no run file"):
        read_run(tmp_path / "missing.h5")


@pytest.mark.parametrize("step_chord", [False, True])
def test_a_secant_run_resumes_bitwise_with_its_tangent_memory(small_spec, rev_cache, tmp_path, step_chord):
    """The "secant" tangent carries a Broyden-updated tangent from step to step (with step_chord, updated by each
    step's chord at its commit too): the checkpoint keeps it (run.h5 checkpoint/material), so a resumed run
    continues on the uninterrupted path; the companion, resumed without it, measures a new tangent and leaves
    that path (another residual, other REV runs)."""

    def run(out, stepping, **arguments):
        settings = DemSettings(tangent="secant", step_chord=step_chord)
        with DemMaterial(small_spec, 4, settings, pool="inprocess", cache_dir=rev_cache, **arguments) as m:
            return run_two_scale(
                drained_problem(m, small_spec.sigma0), stepping, NEWTON, out, checkpoint_every=2,
                resume="states" in arguments, config={"case": "secant"},
            )  # fmt: skip

    full = run(tmp_path / "full", Stepping(n_steps=3)).data
    run(tmp_path / "cut", Stepping(load_factors=(1 / 3, 2 / 3)))
    arguments = material_arguments(tmp_path / "cut" / "run.h5")
    assert set(arguments["tangent_memory"]) == {"tangent_age", "tangent", "committed_P"}
    for folder, memory in (("resumed", arguments["tangent_memory"]), ("forgetful", {})):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "run.h5").write_bytes((tmp_path / "cut" / "run.h5").read_bytes())
        resumed = run(tmp_path / folder, Stepping(n_steps=3), **{**arguments, "tangent_memory": memory}).data
        last = [(run.history["residual"][3], run.history["rev_runs"][3]) for run in (resumed, full)]
        same = last[0] == last[1]
        if folder == "resumed":
            assert same, last
            assert_reproduced("F after resuming", np.stack(resumed.fields["F"]), np.stack(full.fields["F"]))
        else:
            assert not same


class _FailingAfter(_WatchingMaterial):
    """A DemMaterial whose evaluations fail (fem's MaterialFailure) once it has committed ``commits`` steps."""

    def __init__(self, material, commits):
        super().__init__(material, None)
        self._left = commits

    def evaluate(self, F, tangent=True):
        from fem.errors import MaterialFailure

        if self._left == 0:
            raise MaterialFailure("planted failure")
        return self._material.evaluate(F, tangent)

    def commit(self):
        self._material.commit()
        self._left -= 1


def test_a_stopped_run_is_checkpointed_at_its_last_converged_step(small_spec, rev_cache, tmp_path):
    """A run that stops (its third step cannot converge: a planted material failure) keeps a checkpoint at
    its last converged step (2), not at the last periodic one (step 1 here)."""
    from fem.errors import ConvergenceError

    with DemMaterial(small_spec, 4, pool="inprocess", cache_dir=rev_cache) as material:
        failing = _FailingAfter(material, 2)
        with pytest.raises(ConvergenceError, match="planted failure"):
            run_two_scale(
                drained_problem(failing, small_spec.sigma0), Stepping(n_steps=3), NEWTON, tmp_path, checkpoint_every=5
            )
    data = read_run(tmp_path / "run.h5")
    assert data.status == "stopped" and data.n_records == 3
    assert data.checkpoint.step == 2 and np.array_equal(data.checkpoint.committed_F, data.fields["F"][-1])
