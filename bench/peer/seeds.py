"""The benchmark over several REV samples: one row per seed, the mean, and the curves.

A 400-disc REV is one realisation: its peak and the strain of its stress drops are random (YADE-NOTES),
so one sample's accuracy difference between the two codes may be the sample's, not the code's. This
reads benchmark folders made with ``python3 -m bench.peer --seed N ... --out DIR`` (any seeds, one case
or both) and writes, to ``--out``:

- ``seeds.md``: per seed and case, each side's max relative deviation of q/p' from the slow direct DEM up
  to its peak, the peaks, and the wall time to 1 % axial strain with the ratio peer / ours; then the
  mean and the number of seeds where ours is at least as accurate as the peer;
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
    return {"seed": int(settings.get("seed", 0)), "folder": str(folder), "direct": direct, "cases": cases}


def _number(value: float, fmt: str) -> str:
    return format(value, fmt) if math.isfinite(value) else "n/a"


def _speed(peer: dict, ours: dict) -> float:
    """Peer time / our time to 1 % axial strain (nan when either did not get there)."""
    return (
        peer["time_1"] / ours["time_1"] if math.isfinite(peer["time_1"]) and math.isfinite(ours["time_1"]) else math.nan
    )


def table(benches: list[dict]) -> list[str]:
    """Markdown rows per seed and case, then per case and variant the mean over the seeds."""
    lines = [
        "| seed | case | side | max deviation of q/p' to the DEM's peak | peak q/p' (DEM) | strain at peak (DEM) "
        "| time to 1 % (s) | peer / ours to 1 % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    pooled: dict[tuple[str, str], list[tuple[float, float, bool]]] = {}
    for bench in sorted(benches, key=lambda b: b["seed"]):
        for case, sides in bench["cases"].items():
            peer = sides["peer"][1]
            for label, (_side, m) in sides.items():
                speed = math.nan if label == "peer" else _speed(peer, m)
                lines.append(
                    f"| {bench['seed']} | {case} | {label} | {m['deviation']:.2%} "
                    f"| {m['peak']:.3f} ({m['ref_peak']:.3f}) "
                    f"| {m['peak_eps']:.4f} ({m['ref_eps']:.3f}) | {_number(m['time_1'], '.1f')} "
                    f"| {'' if label == 'peer' else _number(speed, '.2f')} |"
                )
                at_least = m["deviation"] <= peer["deviation"]
                pooled.setdefault((case, label), []).append((m["deviation"], speed, at_least))
    lines += [
        "",
        "| case | side | seeds | mean max deviation | median | ours at least as accurate | mean peer / ours to 1 % |",
    ]
    lines.append("|---|---|---|---|---|---|---|")
    for (case, label), rows in pooled.items():
        dev = np.array([r[0] for r in rows])
        speed = np.array([r[1] for r in rows])
        better = "" if label == "peer" else f"{sum(r[2] for r in rows)} of {len(rows)}"
        mean_speed = (
            ""
            if label == "peer"
            else _number(float(np.nanmean(speed)) if np.isfinite(speed).any() else math.nan, ".2f")
        )
        lines.append(
            f"| {case} | {label} | {len(rows)} | {np.mean(dev):.2%} | {np.median(dev):.2%} | {better} | {mean_speed} |"
        )
    return lines


def figure(benches: list[dict], path: Path) -> None:
    """q/p' against axial strain: one panel per seed and case, the direct DEM and every side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(b, case) for b in sorted(benches, key=lambda b: b["seed"]) for case in b["cases"]]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.4), squeeze=False, sharey=True)
    for ax, (bench, case) in zip(axes[0], panels, strict=True):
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
    axes[0][0].set_ylabel("q / p'")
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
