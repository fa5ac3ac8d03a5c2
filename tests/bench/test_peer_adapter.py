"""Smoke test of bench/peer's adapter: it still imports YADE's own FEMxDEM from its installed files, the
obstacles it works around are still there, and one real load step of the peer runs on our packing; and the
benchmark's page (docs/validation/peer.md) from a benchmark folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench.peer import adapter
from bench.peer import page as peer_page
from cases.provenance import Provenance
from tests.bench.helpers import ROOT, project_python

needs_escript = pytest.mark.skipif(
    adapter.escript_missing() is not None, reason=f"the peer needs escript: {adapter.escript_missing()}"
)


def _python(code: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    base = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=cwd,
        env=adapter.escript_env(base),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@needs_escript
def test_adapter_imports_the_installed_peer(tmp_path):
    probe = _python(
        "import json, sys\n"
        "from bench.peer import adapter\n"
        "ms = adapter.load_peer()\n"
        "import simDEM, yadeimport\n"
        "print(json.dumps({'ms': ms.__file__, 'sim': simDEM.__file__, 'prompt': ms.input is adapter._no_prompt,\n"
        "  'pert_missing': not hasattr(simDEM, 'getStressTensor'), 'omega': simDEM.Omega is yadeimport.Omega,\n"
        "  'multiscale': hasattr(ms, 'MultiScale'), 'no_sys_path': str(adapter.peer_dir()) not in sys.path}))",
        tmp_path,
    )
    assert probe.returncode == 0, probe.stderr[-2000:]
    found = json.loads(probe.stdout.strip().splitlines()[-1])
    folder = adapter.peer_dir()
    assert Path(found["ms"]) == folder / "msFEM2D.py" and Path(found["sim"]) == folder / "simDEM.py"
    assert found["prompt"] and found["omega"] and found["multiscale"] and found["no_sys_path"]
    # The usePert obstacle: when simDEM gets its perturbation functions back, make_multiscale may allow it.
    assert found["pert_missing"], "simDEM has getStressTensor again: revisit adapter.make_multiscale(use_pert)"


@needs_escript
def test_adapter_refuses_what_the_peer_cannot_do(tmp_path):
    probe = _python(
        "from bench.peer import adapter\n"
        "for kwargs in ({'use_pert': True}, {}):\n"
        "    try:\n"
        "        adapter.make_multiscale(None, 4, 2, **kwargs)\n"
        "    except adapter.PeerError as error:\n"
        "        print('refused:', error)\n",
        tmp_path,
    )
    assert probe.returncode == 0, probe.stderr[-2000:]
    lines = probe.stdout.strip().splitlines()
    assert len(lines) == 2 and "usePert" in lines[0] and "0.yade.gz" in lines[1], probe.stdout


@needs_escript
def test_one_peer_step_on_our_packing(tmp_path, cache_dir):
    from bench.peer.packing import export_packing
    from yade_rev import RevSpec

    info = export_packing(RevSpec(n_discs=50), tmp_path, cache_dir=cache_dir)
    job = {
        "kind": "rough",
        "n_steps": 1,
        "strain_per_step": 1e-3,
        "workers": 2,
        "width": 1.0,
        "height": 1.0,
        "sigma": 1e5,
        "lz": info["lz"],
        "elements": 1,
        "result": str(tmp_path / "result.json"),
    }
    (tmp_path / "job.json").write_text(json.dumps(job))
    probe = _python("import sys; from bench.peer.peer_side import main; main(['job.json'])", tmp_path)
    assert probe.returncode == 0, probe.stderr[-2000:]
    result = json.loads((tmp_path / "result.json").read_text())
    step = result["steps"][1]
    assert result["status"] == "complete" and result["n_gauss"] == 4 and result["unknown_inputs"] == 0
    # Each iterate runs every Gauss point's REV once, the first trial included; each run is >= 2 DEM steps.
    assert step["rev_runs"] == 4 * step["shear_calls"] and step["shear_calls"] >= 1 + (step["iterations"] > 0)
    assert step["dem_steps"] >= 2 * step["rev_runs"]
    # The reference is our consolidated sample (-sigma0 I); one step of axial compression loads it axially.
    s0, s1 = result["steps"][0]["cauchy"], step["cauchy"]
    assert abs(s0[0][0] / -1e5 - 1) < 1e-2 and abs(s0[1][1] / -1e5 - 1) < 1e-2
    assert s1[1][1] < 1.05 * s0[1][1]


@needs_escript
def test_the_benchmark_end_to_end(tmp_path, cache_dir):
    """`python3 -m bench.peer` on one small step: the slow direct DEM, the peer and our default, the table;
    on a sample other than seed 0, then summarised over samples by `bench.peer.seeds`.
    (A refactor once broke the benchmark at its first line unnoticed; this keeps it honest.)"""
    out = tmp_path / "bench"
    argv = ["--discs", "50", "--strain", "0.001", "--cases", "lubricated", "--variants", "default", "--seed", "1"]
    done = project_python(
        "-m", "bench.peer", *argv, "--timeout", "300", "--out", str(out), cache_dir=cache_dir, timeout=600
    )
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    numbers = json.loads((out / "bench-peer.json").read_text())["lubricated"]
    for side in ("peer", "ours default"):
        m = numbers[side]
        assert m["status"] == "complete" and m["reached"] == pytest.approx(1e-3), (side, m)
        assert 0 <= m["deviation"] < 0.5 and m["rev_runs_per_step"] > 0 and m["dem_steps_per_step"] > 0, (side, m)
    table = (out / "bench-peer.md").read_text()
    assert "| REV runs per step |" in table and "## Acceptance" in table
    assert "seed = 1" in (out / "ours-lubricated-default" / "config.toml").read_text()
    assert (out / "provenance.json").is_file()
    page = peer_page.page(out, tmp_path / "docs")
    assert "| REV runs per step |" in page.read_text()

    summary = tmp_path / "summary"
    done = project_python("-m", "bench.peer.seeds", str(out), "--out", str(summary), cache_dir=cache_dir, timeout=120)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    rows = (summary / "seeds.md").read_text()
    deviation = f"{numbers['ours default']['deviation']:.2%}"
    assert f"| 1 | lubricated | ours default | {deviation} |" in rows, rows
    assert "| lubricated | ours default | 1 |" in rows and (summary / "seeds.png").stat().st_size > 10_000


def test_the_page_is_the_latest_table_under_one_header(tmp_path):
    """A benchmark folder's bench-peer.md becomes docs/validation/peer.md; a second one replaces it."""
    out, docs = tmp_path / "bench", tmp_path / "docs"
    out.mkdir()
    Provenance("abc1234", "2026-12-25", "2 cores").write(out)
    for value in ("8.12", "9.99"):
        head = "# FEM x DEM side by side: 400 discs\n\n## Acceptance (issue 15)\n\n"
        table = head + f"| metric | peer |\n|---|---|\n| x | {value} |\n"
        (out / "bench-peer.md").write_text(table)
        assert peer_page.main(["--from", str(out), "--docs", str(docs)]) == 0
    text = (docs / "peer.md").read_text()
    headers = [line for line in text.splitlines() if line.startswith("Generated by `")]
    assert len(headers) == 1 and "commit abc1234, 2026-12-25, 2 cores" in headers[0]
    assert "| x | 9.99 |" in text and "8.12" not in text and text.count("| metric | peer |") == 1
    assert "## Acceptance\n" in text and "issue" not in text
    assert peer_page.main(["--from", str(tmp_path / "none"), "--docs", str(docs)]) == 2
