"""The MPI pool under a real ``mpiexec -n 3`` on loopback (Open MPI, mpi4py): rank 0 runs the FEM of a
one-element case through the CLI, ranks 1 and 2 its four Gauss points.

Results equal the process pool with 2 workers (same owners, same messages: bitwise) and the in-process
pool, both up to YADE's round-off alternative (tests/coupling/reproduce.py); a killed rank stops the
run within a bounded time naming the rank, and its checkpoint resumes under the process pool, whose
checkpoint resumes under MPI; a stopped (hung) rank stops the run after the timeout.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from coupling.mpi import mpiexec_command
from tests.coupling.reproduce import assert_reproduced

ROOT = Path(__file__).resolve().parents[2]
# 50 discs, one Q8 element (4 Gauss points), 4 load steps, a checkpoint after every step.
TINY = [
    "biaxial-drained-lubricated",
    "--no-direct",
    "--set",
    "rev.n_discs=50",
    "--set",
    "loading.n_steps=4",
    "--set",
    "loading.axial_strain=0.004",
    "--set",
    "mesh.nx=1",
    "--set",
    "mesh.ny=1",
    "--set",
    "output.checkpoint_every=1",
]
FIELDS = ("fields/P", "fields/u", "fields/F", "history/rev_runs", "history/saved_runs", "checkpoint/committed_F")
STOP_WITHIN = 60.0  # s from the kill to mpiexec's exit


def _env(cache_dir, **extra) -> dict:
    from coupling.mpi import loopback_env

    return loopback_env({**os.environ, "FEMXDEM_CACHE": str(cache_dir), "MPLBACKEND": "Agg", **extra})


def _launch(
    pool: str, out: Path, cache_dir, *extra: str, timeout: str = "60", grace: str = "10", via_case: bool = False
) -> subprocess.Popen:
    """Start ``python3 -m cases run TINY`` with ``pool`` (mpi: under mpiexec with 3 ranks); ``timeout``: the
    MPI pool's silence timeout; ``grace``: Open MPI's delay from a rank's death to SIGTERM, then to SIGKILL;
    ``via_case``: choose the pool with ``--set pool.kind=...`` (the case's [pool] kind), not ``--pool``."""
    chosen = ["--set", f'pool.kind="{pool}"'] if via_case else ["--pool", pool]
    args = ["-m", "cases", "run", *TINY, "--out", str(out), *chosen, *extra]
    if pool == "mpi":
        command = mpiexec_command(3, args)
    else:
        command = [sys.executable, *args, *(["--workers", "2"] if pool == "process" else [])]
    env = _env(cache_dir, COUPLING_MPI_TIMEOUT=timeout) | {"OMPI_MCA_odls_base_sigkill_timeout": grace}
    return subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(process: subprocess.Popen, timeout: float = 600) -> tuple[int, str]:
    _, stderr = process.communicate(timeout=timeout)
    return process.returncode, stderr


def _run(pool: str, out: Path, cache_dir, *extra: str) -> Path:
    code, stderr = _finish(_launch(pool, out, cache_dir, *extra))
    assert code == 0, f"{pool}: exit {code}\n{stderr[-3000:]}"
    return out


def _read(path: Path) -> dict:
    with h5py.File(path) as h5:
        return {name: h5[name][()] for name in FIELDS} | {"status": h5.attrs["status"], "message": h5.attrs["message"]}


def _children(parent: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == parent:
                found.append(int(entry.name))
        except (OSError, IndexError, ValueError):
            continue
    return found


def _mpi_rank_pid(mpiexec: int, rank: int) -> int:
    """The pid of MPI rank ``rank`` of a local mpiexec (its ranks are its children)."""
    for pid in _children(mpiexec):
        try:
            environ = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"OMPI_COMM_WORLD_RANK={rank}".encode() in environ:
            return pid
    raise AssertionError(f"no MPI rank {rank} among the children of mpiexec {mpiexec}")


def _worker_pid(coordinator: int) -> int:
    """The pid of a ProcessPool worker of ``coordinator``."""
    for pid in _children(coordinator):
        if b"coupling.worker" in Path(f"/proc/{pid}/cmdline").read_bytes():
            return pid
    raise AssertionError(f"no coupling.worker child of {coordinator}")


def _wait_for_checkpoint(process: subprocess.Popen, stage: Path, after: int = 0, timeout: float = 300) -> int:
    """Wait until the unfinished run has a checkpoint beyond step ``after`` (the run still going); its step."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert process.poll() is None, f"the run ended (exit {process.returncode}) before it could be interrupted"
        try:
            with h5py.File(stage / "run.h5") as h5:
                if "checkpoint" in h5 and h5["checkpoint"].attrs["step"] > after:
                    return int(h5["checkpoint"].attrs["step"])
        except (OSError, KeyError):
            pass
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint in {stage} after {timeout} s")


@pytest.fixture(scope="module")
def complete(tmp_path_factory, cache_dir):
    """Uninterrupted runs of the tiny case under each pool: {pool: run folder}."""
    base = tmp_path_factory.mktemp("mpi-runs")
    return {pool: _run(pool, base / pool, cache_dir) for pool in ("inprocess", "process", "mpi")}


@pytest.mark.mpi
def test_mpi_equals_process_pool_bitwise_and_inprocess_pool(complete):
    mpi, process, inprocess = (_read(complete[pool] / "run.h5") for pool in ("mpi", "process", "inprocess"))
    assert mpi["status"] == "complete"
    # Same owners, messages and stores as 2 worker processes: bitwise equal, except when YADE takes its rare
    # round-off alternative in one of the runs (seen once in about ten comparisons: P bitwise, u ~round-off).
    bitwise = [assert_reproduced(f"{name} MPI vs process pool", mpi[name], process[name]) for name in FIELDS[:3]]
    if all(bitwise):
        for name in FIELDS[3:]:
            assert np.array_equal(mpi[name], process[name]), f"{name}: MPI (2 worker ranks) != process pool (2 workers)"
    for name in ("fields/P", "fields/u", "checkpoint/committed_F"):
        assert_reproduced(f"{name} MPI vs in-process", mpi[name], inprocess[name])
    # Dedupe: identical Gauss points share runs within each rank (as within each worker process);
    # across ranks they do not: the in-process pool (one store) shares more.
    runs = {pool: int(data["history/rev_runs"].sum()) for pool, data in (("mpi", mpi), ("inprocess", inprocess))}
    assert mpi["history/saved_runs"].sum() > 0, "no run shared within a rank"
    print(f"REV runs: MPI 2 ranks {runs['mpi']}, in-process {runs['inprocess']}")


@pytest.mark.mpi
def test_run_log_has_busy_and_idle_time_of_every_rank(complete):
    lines = [line for line in (complete["mpi"] / "run.log").read_text().splitlines() if "MPI evaluate" in line]
    with h5py.File(complete["mpi"] / "run.h5") as h5:
        iterations = int(h5["history/iterations"][()].sum())
    assert len(lines) >= iterations > 0
    for line in lines:
        busy_idle = line.split("by rank ")[1].split(",")[0].split()
        assert [entry.split(":")[0] for entry in busy_idle] == ["1", "2"], line
        assert all(float(value) >= 0 for entry in busy_idle for value in entry.split(":")[1].split("/")), line


@pytest.mark.mpi
def test_records_of_worker_ranks_and_processes_reach_the_run_log(complete):
    for pool in ("mpi", "process"):
        text = (complete[pool] / "run.log").read_text()
        for worker in (0, 1):
            assert f"yade_rev.rev: worker {worker}: loaded the prepared REV" in text, f"{pool}: worker {worker}"


@pytest.mark.mpi
def test_killed_rank_stops_the_run_naming_it_and_checkpoints_resume_across_pools(complete, tmp_path, cache_dir):
    """MPI, a rank killed -> resumed under the process pool, its driver killed -> resumed under MPI to the end
    (a process-pool worker killed is replaced without stopping the run: tests/coupling/test_recovery.py)."""
    out = tmp_path / "killed"
    stage = out.with_name("killed.partial")
    process = _launch("mpi", out, cache_dir)
    first = _wait_for_checkpoint(process, stage, after=0)
    os.kill(_mpi_rank_pid(process.pid, 2), signal.SIGKILL)
    killed = time.monotonic()
    code, stderr = _finish(process, timeout=STOP_WITHIN + 30)
    assert time.monotonic() - killed < STOP_WITHIN, "the run did not stop in time"
    assert code != 0
    assert "MPI rank 2" in stderr and "worker 1" in stderr, stderr[-3000:]
    stopped = _read(stage / "run.h5")
    assert stopped["status"] == "failed" and "MPI rank 2" in stopped["message"]

    process = _launch("process", out, cache_dir, "--resume")
    _wait_for_checkpoint(process, stage, after=first)
    process.kill()  # the driver (SIGKILL): its workers die with it, the run file keeps its checkpoint
    process.wait(timeout=STOP_WITHIN)

    _run("mpi", out, cache_dir, "--resume")
    resumed, reference = _read(out / "run.h5"), _read(complete["process"] / "run.h5")
    for name in ("fields/P", "fields/u", "checkpoint/committed_F"):
        assert_reproduced(f"{name} resumed MPI -> process -> MPI", resumed[name], reference[name])


@pytest.mark.mpi
def test_hung_rank_stops_the_run_after_the_timeout(tmp_path, cache_dir):
    out = tmp_path / "hung"
    process = _launch("mpi", out, cache_dir, timeout="5", grace="1", via_case=True)
    _wait_for_checkpoint(process, out.with_name("hung.partial"))
    rank = _mpi_rank_pid(process.pid, 1)
    os.kill(rank, signal.SIGSTOP)  # alive, silent: only the heartbeat timeout can tell
    stopped = time.monotonic()
    try:
        code, stderr = _finish(process, timeout=STOP_WITHIN + 30)
    finally:
        if Path(f"/proc/{rank}").exists():
            os.kill(rank, signal.SIGKILL)
    assert time.monotonic() - stopped < STOP_WITHIN
    assert code != 0 and "MPI rank 1 silent for" in stderr and "timeout 5 s" in stderr, stderr[-3000:]
    assert _read(out.with_name("hung.partial") / "run.h5")["status"] == "failed"


def test_mpi4py_is_imported_only_for_the_mpi_pool():
    code = (
        "import sys, coupling, coupling.pools, coupling.material, cases.cli, cases.runner\n"
        "from cases.config import load_case\n"
        "assert load_case('oedometer', overrides=['pool.kind=\"mpi\"']).pool.kind == 'mpi'\n"
        "assert 'mpi4py' not in sys.modules, 'mpi4py imported (it initialises MPI)'\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
