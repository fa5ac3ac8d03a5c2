"""One run per folder, resumes checked before anything is loaded or written, no silent loss of a
checkpointed run. YADE-free: the run files are written with coupling.runfile."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cases.config import load_case
from cases.errors import RunFolderError
from cases.run_folder import coupling_config, run_lock, staging_dir
from cases.runner import run_case
from coupling.runfile import Checkpoint, RunData, write_run


def _snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _partial(out: Path, config: dict, checkpointed: bool = True) -> Path:
    """An interrupted run folder OUT.partial holding a run file (and config.toml, run.log)."""
    stage = staging_dir(out)
    stage.mkdir(parents=True)
    data = RunData(config, np.zeros((4, 2)), np.zeros((1, 4), dtype=np.int64), "Q4")
    data.append({"step": 0, "load_factor": 0.0}, {}, {})
    if checkpointed:
        data.checkpoint = Checkpoint(3, {"step": np.array(3)}, {0: "k"}, {"k": b"state"}, np.eye(2)[None])
    write_run(stage / "run.h5", data)
    (stage / "config.toml").write_text("# the interrupted run's own config\n")
    (stage / "run.log").write_text("log\n")
    return stage


def test_a_checkpointed_partial_is_never_deleted_silently(tmp_path):
    case = load_case("oedometer", preset="quick")
    out = tmp_path / "run"
    stage = _partial(out, coupling_config(case))
    before = _snapshot(tmp_path)
    with pytest.raises(RunFolderError, match="checkpointed at step 3: continue it with --resume"):
        run_case(case, out)
    assert _snapshot(tmp_path) == before and stage.is_dir()


def test_a_resume_with_other_settings_names_them_and_changes_nothing(tmp_path):
    case = load_case("oedometer", preset="quick")
    out = tmp_path / "run"
    _partial(out, coupling_config(load_case("oedometer", preset="quick", overrides=["rev.n_discs=64"])))
    before = _snapshot(tmp_path)
    with pytest.raises(RunFolderError, match=r"other settings: rev\.n_discs differ") as caught:
        run_case(case, out, resume=True)
    assert "\n" not in str(caught.value)
    assert _snapshot(tmp_path) == before


def test_a_second_run_into_the_same_folder_is_refused(tmp_path):
    stage = tmp_path / "run.partial"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path; from cases.run_folder import run_lock\n"
            "with run_lock(Path(sys.argv[1])):\n    print('locked', flush=True); time.sleep(60)",
            str(stage),
        ],
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(RunFolderError, match=rf"another run \(pid {holder.pid}\) is writing into it"):
            with run_lock(stage):
                pass
    finally:
        holder.kill()
        holder.wait()
    # The kernel released the dead holder's lock: the folder is free again.
    deadline = time.monotonic() + 10
    while True:
        try:
            with run_lock(stage):
                break
        except RunFolderError:
            assert time.monotonic() < deadline
            time.sleep(0.1)


def test_a_foreign_checkpoint_is_refused_before_any_worker_starts(tmp_path, monkeypatch):
    from coupling.run import material_arguments
    from yade_rev.errors import UntrustedStateError
    from yade_rev.state import RevState

    state = RevState(F=np.eye(2), P=-np.eye(2), cauchy=-np.eye(2), spec_key="s", payload=b"not run")
    monkeypatch.setenv("FEMXDEM_CACHE", str(tmp_path / "someone-else"))
    foreign = state.to_bytes()  # signed with another user's key
    monkeypatch.undo()
    stage = _partial(tmp_path / "run", {"a": 1})
    data = RunData({"a": 1}, np.zeros((4, 2)), np.zeros((1, 4), dtype=np.int64), "Q4")
    data.append({"step": 0, "load_factor": 0.0}, {}, {})
    data.checkpoint = Checkpoint(3, {"step": np.array(3)}, {0: "k"}, {"k": foreign}, np.eye(2)[None])
    write_run(stage / "run.h5", data)
    with pytest.raises(UntrustedStateError, match="--trust-states"):
        material_arguments(stage / "run.h5")
    assert material_arguments(stage / "run.h5", trust=True)["trust_states"] is True


def test_a_setting_added_since_the_run_started_does_not_block_its_resume():
    """A run saved before a setting existed resumes when the setting holds its default (the behaviour the
    run had), and not when it holds another value."""
    from cases.config import load_case
    from cases.run_folder import coupling_config, default_tables, settings_differences

    case = load_case("biaxial-drained-rough")
    current = coupling_config(case)
    saved = json.loads(json.dumps(current))
    del saved["solver"]["floor_correction"]  # written by a version without it
    assert settings_differences(saved, current, defaults=default_tables(case)) == set()
    current["solver"]["floor_correction"] = 0.5
    assert settings_differences(saved, current, defaults=default_tables(case)) == {"solver.floor_correction"}


def test_the_seeding_of_the_gauss_points_is_part_of_a_runs_identity():
    """One sample per Gauss point or the same one everywhere are two runs: a resume of the other is refused
    (a run saved before the seeding was recorded resumes only with the default, the same sample)."""
    from dataclasses import replace

    from cases.config import load_case
    from cases.run_folder import coupling_config, default_tables, settings_differences

    case = load_case("biaxial-drained-localising", preset="quick")
    seeded = coupling_config(case)
    assert seeded["pool"] == {"heterogeneous_seeds": True}
    shared = replace(case, pool=replace(case.pool, heterogeneous_seeds=False, workers=2, kind="inprocess"))
    assert settings_differences(seeded, coupling_config(shared)) == {"pool.heterogeneous_seeds"}
    old = json.loads(json.dumps(seeded))
    del old["pool"]
    assert settings_differences(old, coupling_config(shared), defaults=default_tables(case)) == set()
    assert settings_differences(old, seeded, defaults=default_tables(case)) == {"pool.heterogeneous_seeds"}
