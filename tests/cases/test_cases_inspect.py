"""``python3 -m cases inspect`` and ``cases branch`` on one tiny run folder (made once: 50-disc REVs, one Q8
element, 3 steps, in-process pool): every view prints the numbers run.h5 holds, the views that rerun REVs
or steps run real YADE, and bad input is one line with status 2."""

from __future__ import annotations

import re
import shutil

import h5py
import numpy as np
import pytest

from cases.cli import main
from coupling.runfile import read_run
from tests.cases.helpers import tiny_run


@pytest.fixture(scope="module")
def folder(tmp_path_factory, cache_dir):
    return tiny_run(tmp_path_factory.mktemp("inspect") / "tiny", cache_dir, n_steps=3, axial_strain=0.003)


@pytest.fixture
def inspect(folder, capsys, cache_dir, monkeypatch):
    """Run ``cases inspect FOLDER ARGS``; its exit status and the lines it printed."""
    monkeypatch.setenv("FEMXDEM_CACHE", str(cache_dir))

    def run(*args: str, where=None) -> tuple[int, list[str], str]:
        capsys.readouterr()
        code = main(["inspect", str(where or folder), *args])
        captured = capsys.readouterr()
        return code, captured.out.splitlines(), captured.err

    return run


def _run(folder):
    return read_run(folder / "run.h5", checkpoint=False)


def test_steps_has_one_line_per_committed_step_with_its_numbers(folder, inspect):
    code, lines, _ = inspect("steps")
    run = _run(folder)
    assert code == 0 and lines[0].startswith(f"{folder}: 3 committed step(s), status complete")
    rows = [line.split() for line in lines if re.match(r"\s+\d+\s+\d\.\d{4}\s", line)]
    assert [int(row[0]) for row in rows] == [1, 2, 3]
    assert [int(row[2]) for row in rows] == run.column("iterations")[1:].astype(int).tolist()
    assert [int(row[4]) for row in rows] == run.column("rev_runs")[1:].astype(int).tolist()
    assert [float(row[6]) for row in rows] == pytest.approx(run.column("residual")[1:], rel=1e-2)
    assert f"{int(run.column('iterations')[1:].sum())} Newton iterations" in lines[-1]


def test_work_recomputes_the_recorded_work(folder, inspect):
    code, lines, _ = inspect("work")
    assert code == 0
    total = np.abs(_run(folder).column("work")[1:]).sum()
    assert f"the run's work {total:.4g}" in lines[0]
    assert "(3 steps): gap 0.0e+00" in lines[1] and lines[-1].startswith("0 stabilised step(s)")


def test_lost_names_the_points_below_the_threshold(folder, inspect):
    code, lines, _ = inspect("lost")
    assert code == 0 and lines[-1] == "points below, from step: 0 from 0"
    # |P| is about 2.6 sigma0 at every point: below 10 sigma0 all 4 are "lost" from the reference on.
    code, lines, _ = inspect("lost", "--below", "10")
    assert code == 0 and sum("GP" in line and "from step 0" in line for line in lines) == 4
    assert lines[-1] == "points below, from step: 4 from 0"
    code, lines, _ = inspect("lost", "--modes", "0", "1", "2", "3")
    assert code == 0 and "zero-energy mode(s) of 9 free DOFs" in lines[0]
    # Every point dead: the stiffness is zero, every free DOF a mode.
    assert ": 9 zero-energy" in lines[0]


def test_stuck_and_drift_rerun_the_committed_states(inspect):
    code, lines, _ = inspect("stuck", "--points", "3", "--only", "1")
    assert code == 0 and "checkpoint at step 3, 3 runs per point" in lines[0]
    row = lines[2].split()
    assert row[0] == "1" and float(row[1]) == pytest.approx(1e-3, rel=1e-3)  # the last increment: 0.003 / 3
    assert all(np.isfinite(float(value)) for value in row[2:])
    code, lines, _ = inspect("drift", "--steps", "1,10", "--only", "0")
    assert code == 0 and "min_steps" in lines[0]
    row = lines[2].split()
    assert row[0] == "0" and len(row) == 5 and 2.0 < float(row[1]) < 3.0  # |P| / sigma0 after 0.3 % strain
    assert 0 < float(row[3]) < 0.1 and 0 < float(row[4]) < 0.1  # the drifts over 1 and 10 steps


def test_newton_shows_every_iterate_of_the_rerun_steps(folder, inspect):
    code, lines, _ = inspect("newton", "--from", "start", "--steps", "2")
    assert code == 0 and "2 step(s) rerun from the start" in lines[0]
    run = _run(folder)
    # Each step: the predictor's iterate and one per Newton iteration, as in the run (bitwise the same run).
    iterates = [line for line in lines if re.match(r"\s+it\s+\d+", line)]
    assert len(iterates) == sum(int(n) + 1 for n in run.column("iterations")[1:3])
    first = [float(line.split("residual ")[1].split()[0]) for line in iterates[: int(run.column("iterations")[1]) + 1]]
    assert first[-1] == pytest.approx(run.column("residual")[1], rel=1e-3)
    assert sum(line.strip().startswith("done: converged") for line in lines) == 2


def test_runs_gives_every_rev_run_of_the_rerun_steps_to_what_asked_for_it(folder, inspect):
    code, lines, _ = inspect("runs", "--steps", "2")
    assert code == 0 and "2 committed step(s) rerun from the start" in lines[0]
    rows = {line[:22].strip(): line[22:].split() for line in lines[2:] if line.startswith("  ")}
    # The rerun is the run's first two steps, bitwise: its runs, category by category, add up to run.h5's.
    recorded = int(_run(folder).column("rev_runs")[1:3].sum())
    assert int(rows["all"][0]) == recorded > 0
    assert sum(int(rows[name][0]) for name in ("predictor", "iterates", "tangents on demand", "line-search trials",
                                                 "failed attempts", "outside attempts")) == recorded  # fmt: skip
    assert int(rows["iterates"][0]) > 0
    n_gp = 4  # one Q8 element
    assert float(rows["all"][1]) == pytest.approx(recorded / (n_gp * 2), abs=0.01)


def test_balance_reads_the_split_and_times_a_rerun(folder, inspect):
    code, lines, _ = inspect("balance")
    runs = int(_run(folder).column("rev_runs")[1:].sum())
    assert code == 0 and f"REV runs per worker [{runs}]" in lines[1]
    code, lines, _ = inspect("balance", "--rerun", "1", "--workers", "2")
    assert code == 0
    assert any(line.strip().startswith("evaluate ") for line in lines)
    workers = [line for line in lines if line.strip().startswith("worker ")]
    assert len(workers) == 2 and all(int(line.split(", ")[1].split()[0]) > 0 for line in workers)


def test_a_branch_resumes_with_its_new_settings(folder, tmp_path, capsys, cache_dir, monkeypatch):
    monkeypatch.setenv("FEMXDEM_CACHE", str(cache_dir))
    out = tmp_path / "branch"
    assert main(["branch", str(folder), str(out), "--set", "solver.max_iterations=17"]) == 0
    said = capsys.readouterr().out
    assert "at step 3" in said and f"--resume --out {out}" in said
    assert main(["run", str(out.with_name("branch.partial") / "config.toml"), "--resume", "--out", str(out)]) == 0
    assert "max_iterations = 17" in (out / "config.toml").read_text()
    assert read_run(out / "run.h5", checkpoint=False).config["solver"]["max_iterations"] == 17
    np.testing.assert_array_equal(_run(out).F, _run(folder).F)  # nothing after the checkpoint to redo


def test_bad_input_is_one_line_and_status_2(folder, inspect, tmp_path):
    code, _, err = inspect("no-such-view")
    assert code == 2 and err.count("\n") == 1 and "unknown view 'no-such-view'" in err and "steps" in err
    code, _, err = inspect("steps", where=tmp_path)
    assert code == 2 and err.count("\n") == 1 and "no run.h5" in err
    bare = tmp_path / "bare"
    shutil.copytree(folder, bare)
    with h5py.File(bare / "run.h5", "r+") as h5:
        del h5["checkpoint"]
    code, _, err = inspect("stuck", where=bare)
    assert code == 2 and err.count("\n") == 1 and "no checkpoint, which the stuck view needs" in err
    code, _, err = inspect("stuck", "--only", "7")
    assert code == 2 and "do not exist (0 to 3)" in err


def test_dead_points_make_no_mechanism_of_the_coarse_mesh_but_a_dead_element_does():
    """The lost view's mode count on the localising case's coarse mesh (no run needed): a few points of the
    band without stiffness leave no zero-energy mode, a whole element without any does."""
    from cases.config import load_case
    from cases.inspect_steps import zero_modes

    case = load_case("biaxial-drained-localising", preset="coarse")
    assert zero_modes(case, []) == (0, 54)
    assert zero_modes(case, [17, 22, 11]) == (0, 54)
    n_zero, _ = zero_modes(case, [16, 17, 18, 19])  # every point of element 4
    assert n_zero > 0
