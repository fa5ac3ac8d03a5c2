"""yade-batch through cases.batch: a tiny table runs, and every port it opens is on loopback."""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from cases.batch import check_table, job_statuses, run_batch
from cases.errors import CaseError

LOOPBACK = ("127.0.0.1", "[::1]", "::1")


def _descendants(root: int) -> set[int]:
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            parents[int(stat.parent.name)] = int(fields[1])
        except (OSError, IndexError, ValueError):
            continue
    tree, grew = {root}, True
    while grew:
        grew = False
        for pid, ppid in parents.items():
            if ppid in tree and pid not in tree:
                tree.add(pid)
                grew = True
    return tree


def _listening(pids: set[int]) -> set[str]:
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    found = set()
    for line in out.splitlines():
        owners = {int(p) for p in re.findall(r"pid=(\d+)", line)}
        if owners & pids:
            found.add(line.split()[3])
    return found


def test_paper_table_validates():
    lines = check_table(Path(__file__).resolve().parents[2] / "cases" / "paper.table")
    assert [line.case for line in lines] == [
        "oedometer",
        "biaxial-undrained",
        "biaxial-drained-rough",
        "biaxial-drained-lubricated",
    ]


def test_bad_table_is_refused(tmp_path):
    table = tmp_path / "bad.table"
    table.write_text("description case rev.n_disks\nx 'oedometer' 50\n")
    with pytest.raises(CaseError, match=r"unknown key rev\.n_disks"):
        run_batch(table, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_job_statuses_read_yade_batchs_global_log(tmp_path):
    (tmp_path / "batch.log").write_text(
        "#1 (oedometer) started on Wed Dec 16 06:09:53 2026\n"
        "#1 (oedometer) done    (exit status 0), duration 00:02:20, log /x/oedometer.log\n"
        "#2 (biaxial-drained-rough) FAILED  (exit status 36608), duration 00:39:53, log /x/rough.log\n"
    )
    assert job_statuses(tmp_path) == {"oedometer": "done", "biaxial-drained-rough": "FAILED"}
    assert job_statuses(tmp_path / "nowhere") == {}


@pytest.mark.skipif(shutil.which("yade-batch") is None or shutil.which("ss") is None, reason="needs yade-batch, ss")
def test_tiny_batch_keeps_every_port_on_loopback(tmp_path):
    table = tmp_path / "tiny.table"
    # no final newline: yade's reader would drop the last character of 50
    table.write_text("description case preset direct_only rev.n_discs\ntiny 'oedometer' 'quick' True 50")
    out = tmp_path / "out"
    proc = run_batch(table, out, popen=True)
    seen: set[str] = set()
    deadline = time.monotonic() + 180
    while proc.poll() is None and time.monotonic() < deadline:
        seen |= _listening(_descendants(proc.pid))
        time.sleep(0.05)
    if proc.poll() is None:
        proc.kill()
    log = proc.stdout.read().decode()
    assert proc.returncode == 0, log + (out / "logs" / "tiny.log").read_text()
    assert seen, "no listening port of the batch was seen"
    ports = {int(a.rsplit(":", 1)[1]) for a in seen}
    # yade-batch's HTTP summary (9080+), the job's Python prompt (9000+) and its XML-RPC (21000+)
    assert any(9080 <= p < 11000 for p in ports), seen
    assert any(21000 <= p for p in ports), seen
    assert all(a.rsplit(":", 1)[0] in LOOPBACK for a in seen), f"ports not on loopback: {sorted(seen)}"
    assert (out / "tiny" / "direct.h5").is_file() and (out / "tiny" / "config.toml").is_file()
    assert job_statuses(out) == {"tiny": "done"}
    assert "n_discs = 50\n" in (out / "tiny" / "config.toml").read_text()
