"""``python3 -m bench.peer``: our FEM x DEM and YADE's own FEMxDEM on one drained biaxial problem, one run.

Same problem for both: 2 x 2 elements of order 2 (ours Q8, the peer's finley Rectangle: 16 Gauss points),
the same REV packing (our prepared reference, exported to the peer's ``0.yade.gz``), 1e-3 axial strain per
load step, lateral pressure sigma0, the same number of worker processes, lubricated and rough platens.
Our side three ways: its defaults, the peer's loading rate (1e5 DEM steps per unit strain, no relaxation)
and the peer's tangent (YADE's contact stiffness: our tangent kind "elastic"). The reference is a slow
direct DEM of the same sample (10x slower than our default rate). Each side runs in its own child process
(bench/peer/measure.py: wall time, peak memory of its process tree); the table (bench/peer/report.py) is
printed and written to OUT/bench-peer.md with the raw numbers in OUT/bench-peer.json and the run's
OUT/provenance.json; ``python3 -m bench.peer.page --from OUT`` makes docs/validation/peer.md of it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from bench.peer import adapter, report
from bench.peer.measure import run_child
from cases.overrides import relaxation_overrides
from cases.provenance import Provenance
from yade_rev import allocator
from yade_rev.spec import QuasiStatic

ROOT = Path(__file__).resolve().parents[2]
PYTHON = "/usr/bin/python3"
CASES = {"lubricated": "biaxial-drained-lubricated", "rough": "biaxial-drained-rough"}
# Our side's settings; "peer-rate": the peer's shear2D applies an increment in max(1e5 max|dE|, 2) steps
# and never relaxes; "peer-rate-relaxed": that loading rate followed by a relaxation; "relaxed": our rate
# followed by yade_rev's default relaxation (the shipped cases do not relax: the solver preset);
# "fixed-steps": the load steps the peer takes (1e-3, cut only when they fail; the rough case otherwise
# sizes them by its worst point, solver.stepping.target_dF); "elastic": the peer's tangent is
# utils.getStressAndTangent, the contact stiffness. "peer-rate-unsettled": the peer's rate without the rough
# case file's settling of drifting REVs (pool.settle_drift, set for our rate: at the peer's, the states are further
# from rest and drift more).
PEER_RATE = ["rev.quasi_static.steps_per_strain=1e5", "rev.quasi_static.min_steps=2"]
PEER_LOADING = [*PEER_RATE, *relaxation_overrides(QuasiStatic().loading_only())]
RELAXED = list(relaxation_overrides(QuasiStatic()))
VARIANTS = {
    "default": [],
    "peer-rate": PEER_LOADING,
    "peer-rate-unsettled": [*PEER_LOADING, "pool.settle_drift=0.0"],
    "peer-rate-relaxed": [*PEER_RATE, *RELAXED],
    "relaxed": RELAXED,
    "fixed-steps": ["solver.stepping.target_dF=1.0"],
    "elastic": ['tangent.kind="elastic"'],
    # The rough case file's step chord off (its effect at the bench's steps: docs/validation/peer.md).
    "no-chord": ["tangent.step_chord=false"],
    "peer-rate-no-chord": [*PEER_LOADING, "tangent.step_chord=false"],
}
STRAIN_PER_STEP = 1e-3


@dataclass(frozen=True)
class Settings:
    discs: int = 400
    strain: float = 0.02
    workers: int = 2
    cases: tuple[str, ...] = ("lubricated", "rough")
    variants: tuple[str, ...] = ("default", "peer-rate", "elastic")
    slow_rate: float = 1e7
    timeout: float = 1800.0
    elastic_timeout: float = 900.0
    out: Path = ROOT / "runs" / "bench-peer"
    seed: int = 0
    # The peer's processes run on the system allocator, as shipped; "jemalloc" preloads ours
    # (yade_rev.allocator: our REV workers' default) into them too, to compare like with like.
    peer_allocator: str = "system"

    @property
    def n_steps(self) -> int:
        return max(1, round(self.strain / STRAIN_PER_STEP))


def common_overrides(s: Settings) -> list[str]:
    return [
        f"rev.n_discs={s.discs}",
        f"rev.seed={s.seed}",
        f"loading.axial_strain={s.n_steps * STRAIN_PER_STEP!r}",
        f"loading.n_steps={s.n_steps}",
        "mesh.nx=2",
        "mesh.ny=2",
        f"output.field_steps=[{s.n_steps}]",
    ]


def _sets(items: list[str]) -> list[str]:
    return [arg for item in items for arg in ("--set", item)]


def _env() -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])])
    return env


def _finished(folder: Path) -> Path:
    """The run folder, or its .partial when the run did not finish."""
    partial = folder.with_name(folder.name + ".partial")
    return folder if (folder / "config.toml").is_file() or not partial.exists() else partial


def run_direct(s: Settings) -> dict:
    """The slow-limit direct DEM (drained path, sigma_xy held at 0) of the same sample."""
    out = s.out / "direct"
    argv = [PYTHON, "-m", "cases", "run", CASES["lubricated"], "--direct-dem", "--out", str(out)]
    argv += _sets(
        [*common_overrides(s), f"direct.n_records={s.n_steps}", f"rev.quasi_static.steps_per_strain={s.slow_rate!r}"]
    )
    child = run_child(argv, log=s.out / "direct.log", env=_env(), cwd=ROOT, timeout=s.timeout)
    return {"child": asdict(child), "folder": str(_finished(out))}


def run_ours(s: Settings, case: str, variant: str) -> dict:
    out = s.out / f"ours-{case}-{variant}"
    argv = [PYTHON, "-m", "cases", "run", CASES[case], "--no-direct", "--workers", str(s.workers), "--out", str(out)]
    argv += _sets(common_overrides(s) + VARIANTS[variant])
    timeout = s.elastic_timeout if variant == "elastic" else s.timeout
    child = run_child(argv, log=s.out / f"ours-{case}-{variant}.log", env=_env(), cwd=ROOT, timeout=timeout)
    return {"child": asdict(child), "folder": str(_finished(out))}


def export(s: Settings) -> dict:
    """Our prepared sample of the case's REV spec, written to OUT/packing/0.yade.gz."""
    from cases.config import load_case

    case = load_case(CASES["lubricated"], overrides=common_overrides(s))
    from bench.peer.packing import export_packing

    info = export_packing(case.rev_spec, s.out / "packing")
    info["sigma0"] = case.sigma0
    return info


def run_peer(s: Settings, case: str, packing: dict) -> dict:
    folder = s.out / f"peer-{case}"
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(packing["path"], folder / adapter.PACKING_FILE)
    job = {
        "kind": case,
        "n_steps": s.n_steps,
        "strain_per_step": STRAIN_PER_STEP,
        "workers": s.workers,
        "width": 1.0,
        "height": 1.0,
        "sigma": packing["sigma0"],
        "lz": packing["lz"],
        "result": str(folder / "result.json"),
    }
    (folder / "job.json").write_text(json.dumps(job, indent=1))
    env = adapter.escript_env(_env())
    if s.peer_allocator == "jemalloc":  # its multiprocessing Pool forks: the workers inherit the preload
        env = allocator.environment({**env, allocator.ENV_ALLOCATOR: "jemalloc"})
    argv = [PYTHON, "-m", "bench.peer.peer_side", str(folder / "job.json")]
    child = run_child(argv, log=s.out / f"peer-{case}.log", env=env, cwd=folder, timeout=s.timeout)
    return {"child": asdict(child), "folder": str(folder), "allocator": s.peer_allocator}


def parse(argv: list[str] | None) -> tuple[Settings, bool, tuple[str, ...]]:
    p = argparse.ArgumentParser(prog="python3 -m bench.peer", description=__doc__.splitlines()[0].strip("`: "))
    p.add_argument("--discs", type=int, default=400, help="discs per REV (default 400, the paper's)")
    p.add_argument("--strain", type=float, default=0.02, help="final axial strain, in steps of 1e-3 (default 0.02)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--cases", default="lubricated,rough", help="comma-separated: lubricated, rough")
    p.add_argument("--variants", default="default,peer-rate,elastic", help=f"our side: {', '.join(VARIANTS)}")
    p.add_argument("--slow-rate", type=float, default=1e7, help="DEM steps per unit strain of the direct DEM")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds per child run before it is killed")
    p.add_argument("--elastic-timeout", type=float, default=900.0, help="the same for our 'elastic' variants")
    p.add_argument("--report-only", action="store_true", help="rebuild the table from OUT/runs.json")
    p.add_argument(
        "--only",
        default="",
        help="comma-separated run names (e.g. ours-rough-elastic): run just these and add them to OUT/runs.json",
    )
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "bench-peer")
    p.add_argument("--seed", type=int, default=0, help="the REV sample's seed (rev.seed), for both codes (default 0)")
    p.add_argument(
        "--peer-allocator",
        choices=("system", "jemalloc"),
        default="system",
        help="the peer's processes' malloc: system (as shipped, default) or jemalloc (our REV workers')",
    )
    a = p.parse_args(argv)
    if a.peer_allocator == "jemalloc" and allocator.jemalloc_library() is None:
        p.error("--peer-allocator jemalloc: libjemalloc2 is not installed (make deps installs it)")
    if a.seed < 0:
        p.error(f"--seed {a.seed}: expected a whole number >= 0")
    cases, variants = tuple(a.cases.split(",")), tuple(a.variants.split(","))
    bad = [c for c in cases if c not in CASES] + [v for v in variants if v not in VARIANTS]
    if bad:
        p.error(f"unknown case or variant {bad}: expected cases from {list(CASES)}, variants from {list(VARIANTS)}")
    settings = Settings(
        discs=a.discs,
        strain=a.strain,
        workers=a.workers,
        cases=cases,
        variants=variants,
        slow_rate=a.slow_rate,
        timeout=a.timeout,
        elastic_timeout=a.elastic_timeout,
        out=a.out.resolve(),
        seed=a.seed,
        peer_allocator=a.peer_allocator,
    )
    return settings, a.report_only, tuple(n for n in a.only.split(",") if n)


def jobs(s: Settings) -> list[tuple[str, object]]:
    """The child runs in order: the reference, then per case the peer and our variants, our "elastic"
    variants last (the slowest: they may end at their timeout)."""
    order = [("direct", lambda packing: run_direct(s))]
    for case in s.cases:
        order.append((f"peer-{case}", lambda packing, c=case: run_peer(s, c, packing)))
        order += [
            (f"ours-{case}-{v}", lambda packing, c=case, v=v: run_ours(s, c, v)) for v in s.variants if v != "elastic"
        ]
    order += [
        (f"ours-{c}-elastic", lambda packing, c=c: run_ours(s, c, "elastic"))
        for c in s.cases
        if "elastic" in s.variants
    ]
    return order


def main(argv: list[str] | None = None) -> int:
    s, report_only, only = parse(argv)
    reason = adapter.escript_missing()
    if reason:
        print(f"bench-peer: {reason}", file=sys.stderr)
        return 2
    s.out.mkdir(parents=True, exist_ok=True)
    record = s.out / "runs.json"
    if report_only:
        print(report.write(s.out, json.loads(record.read_text())))
        return 0
    earlier = json.loads(record.read_text()) if only else {}
    if only and earlier["settings"].get("seed", 0) != s.seed:  # one folder, one sample
        seed = earlier["settings"].get("seed", 0)
        print(f"bench-peer: --only with --seed {s.seed} into {record}, made with --seed {seed}", file=sys.stderr)
        return 2
    preload = allocator.environment(_env()).get("LD_PRELOAD", "")  # what our ProcessPool gives its workers
    ours_allocator = "jemalloc" if "jemalloc" in preload else preload or "system"
    runs: dict = {"settings": {**asdict(s), "out": str(s.out), "ours_allocator": ours_allocator}, "packing": export(s)}
    todo = jobs(s)
    if only:  # add these runs to an earlier invocation's (same settings but for the variants)
        runs = {**earlier, "packing": runs["packing"]}
        runs["settings"]["variants"] = sorted({*runs["settings"]["variants"], *s.variants}, key=list(VARIANTS).index)
        todo = [(name, job) for name, job in todo if name in only]
    steps = f"{s.n_steps} steps of {STRAIN_PER_STEP}"
    print(f"bench-peer: {s.discs} discs (seed {s.seed}), {steps}, {s.workers} workers -> {s.out}")
    for name, job in todo:
        load = os.getloadavg()[0]
        runs[name] = job(runs["packing"])
        runs[name]["load_average"] = [load, os.getloadavg()[0]]
        child = runs[name]["child"]
        end = " (killed at the timeout)" if child["timed_out"] else ""
        print(f"  {name}: {child['wall_time']:.0f} s, load average {load:.1f}{end}", flush=True)
        record.write_text(json.dumps(runs, indent=1, default=str))  # a killed benchmark keeps what ran
    Provenance.now().write(s.out)
    text = report.write(s.out, runs)
    print(text)
    return 0
