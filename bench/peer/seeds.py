"""The benchmark over several REV samples: one row per seed, the mean, and the curves.

A 400-disc REV is one realisation: its peak and the strain of its stress drops are random (YADE-NOTES),
so one sample's accuracy difference between the two codes may be the sample's, not the code's. This
reads benchmark folders made with ``python3 -m bench.peer --seed N ... --out DIR`` (any seeds, one case
or both) and writes, to ``--out``:

- ``seeds.md``: per seed and case, each side's max relative deviation of q/p' from the slow direct DEM up
  to its peak, the peaks, the wall time to 1 % axial strain, and the ratios peer / ours of the time to
  1 % and to the furthest strain both reached; then per side the mean and median over the seeds, the
  number of seeds where ours is at least as accurate as the peer, and the mean ratios; and how far our
  q/p' is from the peer's up to the DEM's peak (the two codes solve the same problem);
- ``seeds.png``: q/p' against axial strain, one panel per seed and case, the direct DEM and both codes.

    PYTHONPATH=. /usr/bin/python3 -m bench.peer.seeds DIR [DIR ...] --out OUT
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from bench.peer import report
from bench.peer.report import Side


def load(folder: Path) -> dict:
    """One benchmark folder: its seed, and per case the direct DEM's curve and each side's Side and metrics."""
    runs = json.loads((folder / "runs.json").read_text())
    settings = runs["settings"]
    direct = report.load_direct(runs["direct"], runs["packing"]["sigma0"])
    cases = {}
    for case in settings["cases"]:
        if f"peer-{case}" not in runs:
            continue
        sides = {"peer": report.load_peer("peer", runs[f"peer-{case}"])}
        for variant in settings["variants"]:
            if f"ours-{case}-{variant}" in runs:
                sides[f"ours {variant}"] = report.load_ours(f"ours {variant}", runs[f"ours-{case}-{variant}"])
        cases[case] = {label: (side, report.metrics(side, direct)) for label, side in sides.items()}
    return {"seed": int(settings.get("seed", 0)), "direct": direct, "cases": cases}


def _number(value: float, fmt: str) -> str:
    return format(value, fmt) if math.isfinite(value) else "n/a"


def _speeds(peer: Side, ours: Side) -> tuple[float, float, float]:
    """Peer time / our time to 1 % axial strain and to the furthest strain both reached (nan where either
    did not get there), and that strain."""
    end = min(float(peer.eps[-1]), float(ours.eps[-1]))

    def speed(strain: float) -> float:
        return report.time_to(peer, strain) / report.time_to(ours, strain)

    return speed(0.01), speed(end), end


def _from_peer(peer: Side, ours: Side, up_to: float) -> float:
    """Max relative deviation of our q/p' from the peer's, at the peer's records up to ``up_to`` (both codes
    solve the same boundary-value problem: this is what separates them, where the direct DEM is an element
    test and the rough case is not one)."""
    eta_peer, eta_ours = report.ratio(peer.cauchy), report.ratio(ours.cauchy)
    keep = (peer.eps > 0) & (peer.eps <= min(up_to, float(ours.eps[-1])) + 1e-9)
    if not keep.any():
        return math.nan
    ours_at = np.interp(peer.eps[keep], ours.eps, eta_ours)
    return float(np.max(np.abs(ours_at - eta_peer[keep]) / eta_peer[keep]))


def _mean(values: list[float]) -> str:
    finite = [v for v in values if math.isfinite(v)]
    return _number(float(np.mean(finite)), ".2f") if finite else "n/a"


def table(benches: list[dict]) -> list[str]:
    """Markdown rows per seed and case, then per case and variant the mean over the seeds."""
    lines = [
        "| seed | case | side | max deviation of q/p' to the DEM's peak | peak q/p' (DEM) | strain at peak (DEM) "
        "| time to 1 % (s) | peer / ours to 1 % | peer / ours to the end (strain) | from the peer, to the DEM's peak |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    pooled: dict[tuple[str, str], list[tuple[float, float, float, bool]]] = {}
    for bench in sorted(benches, key=lambda b: b["seed"]):
        for case, sides in bench["cases"].items():
            peer_side, peer = sides["peer"]
            for label, (side, m) in sides.items():
                if label == "peer":
                    to_1 = to_end = math.nan
                    speeds = "| | | |"
                else:
                    to_1, to_end, end = _speeds(peer_side, side)
                    apart = _from_peer(peer_side, side, m["ref_eps"])
                    speeds = f"| {_number(to_1, '.2f')} | {_number(to_end, '.2f')} ({end:.3f}) | {apart:.2%} |"
                lines.append(
                    f"| {bench['seed']} | {case} | {label} | {m['deviation']:.2%} "
                    f"| {m['peak']:.3f} ({m['ref_peak']:.3f}) "
                    f"| {m['peak_eps']:.4f} ({m['ref_eps']:.3f}) | {_number(m['time_1'], '.1f')} {speeds}"
                )
                at_least = m["deviation"] <= peer["deviation"]
                pooled.setdefault((case, label), []).append((m["deviation"], to_1, to_end, at_least))
    lines += [
        "",
        "| case | side | seeds | mean max deviation | median | ours at least as accurate "
        "| mean peer / ours to 1 % | to the end |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (case, label), rows in pooled.items():
        dev = np.array([r[0] for r in rows])
        if label == "peer":
            tail = "| | | |"
        else:
            better = f"{sum(r[3] for r in rows)} of {len(rows)}"
            tail = f"| {better} | {_mean([r[1] for r in rows])} | {_mean([r[2] for r in rows])} |"
        lines.append(f"| {case} | {label} | {len(rows)} | {np.mean(dev):.2%} | {np.median(dev):.2%} {tail}")
    return lines


def figure(benches: list[dict], path: Path) -> None:
    """q/p' against axial strain: one panel per seed and case, the direct DEM and every side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(b, case) for b in sorted(benches, key=lambda b: b["seed"]) for case in b["cases"]]
    columns = min(3, len(panels))
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False, sharey=True)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax, (bench, case) in zip(axes.flat, panels, strict=False):
        direct = bench["direct"]
        ax.plot(direct.eps_a * 100, direct.ratio, "k-", lw=2, label="direct DEM, slow limit")
        for label, (side, m) in bench["cases"][case].items():
            ax.plot(
                side.eps * 100,
                report.ratio(side.cauchy),
                "o-" if label == "peer" else "s--",
                ms=3,
                label=f"{label} ({m['deviation']:.1%})",
            )
        ax.set_title(f"seed {bench['seed']}, {case} platens", fontsize=9)
        ax.set_xlabel("axial strain (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    for row in axes:
        row[0].set_ylabel("q / p'")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python3 -m bench.peer.seeds", description=__doc__.splitlines()[0])
    p.add_argument("folders", nargs="+", type=Path, help="benchmark folders (each with its runs.json)")
    p.add_argument("--out", type=Path, required=True, help="where seeds.md and seeds.png go")
    a = p.parse_args(argv)
    missing = [str(f) for f in a.folders if not (f / "runs.json").is_file()]
    if missing:
        p.error(f"no runs.json in {missing}: expected folders written by python3 -m bench.peer --out DIR")
    benches = [load(f) for f in a.folders]
    a.out.mkdir(parents=True, exist_ok=True)
    text = "\n".join(["# The benchmark over REV samples", "", *table(benches), ""])
    (a.out / "seeds.md").write_text(text)
    figure(benches, a.out / "seeds.png")
    print(text)
    print(f"figure: {a.out / 'seeds.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
