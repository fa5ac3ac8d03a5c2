"""The benchmark's table: per case, the peer, each variant of ours, and the ratios ours / peer.

Every side is reduced to one :class:`Side` (per converged load step: axial strain, wall time, Newton
iterations, REV runs, DEM steps, the volume-averaged Cauchy stress) and compared with the slow direct DEM
through the stress ratio q/p': the max relative deviation |eta - eta_DEM| / eta_DEM over the records up
to the direct DEM's peak (eta_DEM interpolated at the side's axial strains), and the peak's value and
position. Time "to 1 %" is the summed wall time of the load steps up to the first record at that strain.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

STRAIN_PER_STEP = 1e-3


@dataclass
class Side:
    """One side's run, per converged step (arrays of n; eps and cauchy have the reference row 0 too)."""

    label: str
    status: str
    eps: np.ndarray
    wall: np.ndarray
    iterations: np.ndarray
    rev_runs: np.ndarray
    dem_steps: np.ndarray
    cauchy: np.ndarray
    peak_mb: float
    process_wall: float
    cpu_time: float
    split: dict = field(default_factory=dict)
    message: str = ""


def ratio(cauchy: np.ndarray) -> np.ndarray:
    """q / p' of (n, 2, 2) Cauchy stresses (tension positive)."""
    from cases.mechanics import principal

    s1, s2 = principal(cauchy)
    return np.abs(s1 - s2) / (-(s1 + s2) / 2)


def _cpu(child: dict) -> float:
    """The tree's CPU time; unknown for a run killed at its timeout (its workers were never waited for)."""
    return math.nan if child.get("timed_out") else child.get("cpu_time", math.nan)


def load_ours(label: str, entry: dict) -> Side:
    from cases.config import load_case
    from cases.results import fem_curve
    from coupling.runfile import read_run

    folder = Path(entry["folder"])
    child = entry["child"]
    if not (folder / "run.h5").is_file():
        return _empty(label, f"no run.h5 (exit {child['returncode']}, see {child['log']})", child)
    run = read_run(folder / "run.h5")
    case = load_case(folder / "config.toml")
    curve = fem_curve(case, run, label)
    n = len(curve.eps_a)

    def column(name: str) -> np.ndarray:
        return np.asarray(run.column(name)[1:n], dtype=float)

    status = "timeout" if child.get("timed_out") else run.status
    return Side(
        label,
        status,
        np.asarray(curve.eps_a),
        column("wall_time"),
        column("iterations"),
        column("rev_runs"),
        column("dem_steps"),
        np.asarray(curve.cauchy),
        child["peak_pss_mb"],
        child["wall_time"],
        _cpu(child),
        {
            "YADE in workers": float(np.sum(column("yade_time"))),
            "state switching in workers": float(np.sum(column("switch_time"))),
        },
        run.message,
    )


def load_peer(label: str, entry: dict) -> Side:
    child = entry["child"]
    path = Path(entry["folder"]) / "result.json"
    if not path.is_file():
        return _empty(label, f"no result.json (exit {child['returncode']}, see {child['log']})", child)
    data = json.loads(path.read_text())
    steps = data["steps"]
    rows = steps[1:]
    split: dict[str, float] = {}
    for row in rows:
        for name, seconds in row["worker_time"].items():
            split[f"{name} in workers"] = split.get(f"{name} in workers", 0.0) + seconds
        split["main process (escript, pickling)"] = split.get("main process (escript, pickling)", 0.0) + (
            row["wall_time"] - sum(row["map_time"].values())
        )
    unconverged = sum(1 for row in rows if not row["converged"])
    message = data["message"] + (f"; {unconverged} step(s) ended at iter_max unconverged" if unconverged else "")
    return Side(
        label,
        "timeout" if child.get("timed_out") else data["status"],
        np.array([r["eps_a"] for r in steps]),
        np.array([r["wall_time"] for r in rows]),
        np.array([r["iterations"] for r in rows]),
        np.array([r["rev_runs"] for r in rows]),
        np.array([r["dem_steps"] for r in rows]),
        np.array([r["cauchy"] for r in steps]),
        child["peak_pss_mb"],
        child["wall_time"],
        _cpu(child),
        split,
        message,
    )


def _empty(label: str, message: str, child: dict) -> Side:
    z = np.zeros(0)
    return Side(
        label,
        "failed",
        np.zeros(1),
        z,
        z,
        z,
        z,
        np.full((1, 2, 2), np.nan),
        child["peak_pss_mb"],
        child["wall_time"],
        _cpu(child),
        {},
        message,
    )


def load_direct(entry: dict, sigma0: float):
    from cases.results import direct_curve

    return direct_curve(Path(entry["folder"]) / "direct.h5", sigma0)


def time_to(side: Side, strain: float) -> float:
    """Summed wall time of the steps up to the first record at ``strain`` (nan if never reached)."""
    hit = np.flatnonzero(side.eps[1:] >= strain - 1e-9)
    return float(np.sum(side.wall[: hit[0] + 1])) if hit.size else math.nan


def accuracy(side: Side, direct) -> dict:
    """Max relative deviation of q/p' from the direct DEM up to its peak; the side's peak and position."""
    eta_ref = direct.ratio
    i_peak = int(np.nanargmax(eta_ref[1:])) + 1
    eps_peak = float(direct.eps_a[i_peak])
    eta = ratio(side.cauchy)
    ok = (np.arange(len(side.eps)) > 0) & (side.eps <= eps_peak + 1e-9) & np.isfinite(eta)
    ref = np.interp(side.eps, direct.eps_a, eta_ref)
    dev = float(np.max(np.abs(eta[ok] - ref[ok]) / ref[ok])) if ok.any() else math.nan
    if len(eta) > 1 and np.isfinite(eta[1:]).any():
        j = int(np.nanargmax(eta[1:])) + 1
        peak, at = float(eta[j]), float(side.eps[j])
    else:
        peak, at = math.nan, math.nan
    return {"deviation": dev, "peak": peak, "peak_eps": at, "ref_peak": float(eta_ref[i_peak]), "ref_eps": eps_peak}


def metrics(side: Side, direct) -> dict:
    reached = float(side.eps[-1]) if len(side.eps) else 0.0
    load_steps = reached / STRAIN_PER_STEP
    per = (lambda a: float(np.sum(a)) / load_steps) if load_steps > 0 else (lambda a: math.nan)
    return {
        "status": side.status,
        "reached": reached,
        "time_per_step": per(side.wall),
        "time_05": time_to(side, 0.005),
        "time_1": time_to(side, 0.01),
        "time_2": time_to(side, 0.02),
        "wall_total": float(np.sum(side.wall)),
        "newton_per_step": per(side.iterations),
        "newton_max": int(np.max(side.iterations)) if side.iterations.size else 0,
        "rev_runs_per_step": per(side.rev_runs),
        "dem_steps_per_step": per(side.dem_steps),
        "peak_mb": side.peak_mb,
        "process_wall": side.process_wall,
        "cpu_time": side.cpu_time,
        **accuracy(side, direct),
    }


ROWS = (
    ("time_per_step", "wall time per load step (s)", "{:.2f}"),
    ("time_05", "wall time to 0.5 % axial strain (s)", "{:.1f}"),
    ("time_1", "wall time to 1 % axial strain (s)", "{:.1f}"),
    ("time_2", "wall time to 2 % axial strain (s)", "{:.1f}"),
    ("newton_per_step", "Newton iterations per step", "{:.1f}"),
    ("newton_max", "Newton iterations, most in one step", "{:d}"),
    ("rev_runs_per_step", "REV runs per step", "{:.0f}"),
    ("dem_steps_per_step", "DEM steps per step (all REVs)", "{:.0f}"),
    ("peak_mb", "peak memory, PSS of the process tree (MB)", "{:.0f}"),
    ("deviation", "max rel. deviation of q/p' from the slow DEM, to its peak", "{:.1%}"),
    ("peak", "peak q/p'", "{:.3f}"),
    ("peak_eps", "axial strain at the peak", "{:.3f}"),
    ("process_wall", "whole process incl. start-up (s)", "{:.0f}"),
    ("cpu_time", "CPU time of the process tree (s)", "{:.0f}"),
)
#: The targets: peer time / our time to 2 % axial strain, at equal or better accuracy.
TARGETS = {"lubricated": 10.0, "rough": 3.0}


def _cell(fmt: str, value) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return fmt.format(int(value) if fmt == "{:d}" else value)


def _ratio(ours, peer) -> str:
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in (ours, peer)) or peer == 0:
        return "n/a"
    return f"{ours / peer:.2f}"


def _lower_bound(m: dict, key: str) -> float:
    """The time to the strain of ``key``, or the wall time of all steps when the run ended before it."""
    return m[key] if math.isfinite(m[key]) else m["wall_total"]


def _time_cell(m: dict, key: str) -> str:
    return f"{m[key]:.1f}" if math.isfinite(m[key]) else f"> {m['wall_total']:.0f} (ended at {m['reached']:.3f})"


def _time_ratio(m: dict, peer: dict, key: str) -> str:
    if math.isfinite(m[key]) and math.isfinite(peer[key]):
        return _ratio(m[key], peer[key])
    if math.isfinite(m[key]):  # the peer ended before: ours / peer is below this
        return f"< {m[key] / peer['wall_total']:.2f}"
    if math.isfinite(peer[key]):
        return f"> {m['wall_total'] / peer[key]:.2f}"
    return "n/a"


def case_table(case: str, peer: dict, ours: dict[str, dict], direct) -> list[str]:
    head = ["metric", "peer"] + [c for v in ours for c in (f"ours {v}", "ours/peer")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, name, fmt in ROWS:
        if key in ("time_05", "time_1", "time_2"):  # a run that ended before the strain: its time is a lower bound
            cells = [name, _time_cell(peer, key)]
            for m in ours.values():
                cells += [_time_cell(m, key), _time_ratio(m, peer, key)]
        else:
            cells = [name, _cell(fmt, peer[key])]
            for m in ours.values():
                cells += [_cell(fmt, m[key]), _ratio(m[key], peer[key])]
        lines.append("| " + " | ".join(cells) + " |")
    ended = ["run ended (status at axial strain)", f"{peer['status']} at {peer['reached']:.3f}"]
    for m in ours.values():
        ended += [f"{m['status']} at {m['reached']:.3f}", ""]
    lines.append("| " + " | ".join(ended) + " |")
    lines.append("")
    lines.append(f"Slow direct DEM: peak q/p' {peer['ref_peak']:.3f} at axial strain {peer['ref_eps']:.3f}.")
    if case == "rough":
        lines.append(
            "The rough-platen test is not homogeneous: the direct DEM is its element-test reference, not its twin."
        )
    return lines


def _verdict(case: str, peer: dict, ours: dict[str, dict]) -> list[str]:
    target = TARGETS[case]
    out = []
    for variant, m in ours.items():
        accurate = m["deviation"] <= peer["deviation"] if math.isfinite(m["deviation"]) else False
        if math.isfinite(m["time_2"]) and math.isfinite(peer["time_2"]):
            speed = peer["time_2"] / m["time_2"]
            verdict = "met" if speed >= target else f"missed by a factor {target / speed:.2f}"
            text = f"{speed:.2f}x faster to 2 % (target {target:g}x: {verdict})"
        elif math.isfinite(m["time_2"]):
            speed = peer["wall_total"] / m["time_2"]
            verdict = "met" if speed >= target else "not decided"
            text = (
                f"at least {speed:.2f}x faster to 2 % (the peer ended at {peer['reached']:.3f} after "
                f"{peer['wall_total']:.0f} s; target {target:g}x: {verdict})"
            )
        elif math.isfinite(peer["time_2"]):
            speed = peer["time_2"] / m["wall_total"]
            text = (
                f"did not reach 2 % (ended at {m['reached']:.3f} after {m['wall_total']:.0f} s, the peer "
                f"reached it in {peer['time_2']:.0f} s); at most {speed:.2f}x faster (target {target:g}x: missed)"
            )
        else:
            text = f"neither reached 2 % (ours ended at {m['reached']:.3f}, the peer at {peer['reached']:.3f})"
        acc = "equal or better accuracy" if accurate else "worse accuracy"
        out.append(f"- {case}, ours {variant}: {text}; {acc} ({m['deviation']:.1%} vs {peer['deviation']:.1%}).")
    return out


def _splits(sides: dict[str, Side]) -> list[str]:
    out = []
    for label, side in sides.items():
        total = float(np.sum(side.wall))
        parts = ", ".join(f"{k} {v:.0f} s" for k, v in side.split.items())
        note = f"; {side.message}" if side.message else ""
        out.append(f"- {label}: {total:.0f} s in the load steps ({parts}){note}")
    return out


def ours_allocator(runs: dict) -> str:
    """What our runs' REV workers ran on, as the record says (older records do not say)."""
    return runs["settings"].get("ours_allocator", "not recorded")


def write(out: Path, runs: dict) -> str:
    """Write OUT/bench-peer.md and OUT/bench-peer.json; returns the markdown."""
    s = runs["settings"]
    direct = load_direct(runs["direct"], runs["packing"]["sigma0"])
    lines = [
        f"# FEM x DEM side by side with YADE's FEMxDEM: {s['discs']} discs, 16 Gauss points, "
        f"steps of 1e-3 to {s['strain']:g}, {s['workers']} workers",
        "",
        f"Allocators: our REV workers {ours_allocator(runs)} (yade_rev.allocator); the peer's processes "
        f"{', '.join(sorted({runs[n].get('allocator', 'system') for n in runs if n.startswith('peer-')}))}.",
        "",
    ]
    numbers, verdicts, splits = {}, [], []
    for case in s["cases"]:
        if f"peer-{case}" not in runs:
            lines += [f"## {case} platens", "", "not run", ""]
            continue
        peer_side = load_peer("peer", runs[f"peer-{case}"])
        sides = {f"peer {case}": peer_side}
        peer = metrics(peer_side, direct)
        ours = {}
        for variant in [v for v in s["variants"] if f"ours-{case}-{v}" in runs]:
            side = load_ours(f"ours {variant}", runs[f"ours-{case}-{variant}"])
            sides[f"ours {case} {variant}"] = side
            ours[variant] = metrics(side, direct)
        numbers[case] = {"peer": peer, **{f"ours {v}": m for v, m in ours.items()}}
        lines += [f"## {case} platens", "", *case_table(case, peer, ours, direct), ""]
        verdicts += _verdict(case, peer, ours)
        splits += _splits(sides)
    lines += ["## Acceptance", "", *verdicts, "", "## Where the time goes", "", *splits, ""]
    text = "\n".join(lines)
    (Path(out) / "bench-peer.md").write_text(text)
    (Path(out) / "bench-peer.json").write_text(json.dumps(numbers, indent=1, default=float))
    return text
