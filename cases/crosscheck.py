"""``python3 -m cases crosscheck``: YADE and the native DEM on the same sample along the same strain path.

Both engines start from YADE's consolidated sample of ``RevSpec(n_discs=N)`` (the native one imports it)
and go through the same REV interface: every record is one quasi-static increment of F (loading, then
relaxation, ``Rev.advance``) from the previous record's state. Paths (axial = y, ``eps`` compression
positive, F stays diagonal):

- "isotropic": F = (1 - eps) I;  "shear": pure shear F = diag(1 + eps, 1 - eps);
- "oedometer": F = diag(1, 1 - eps);  "undrained": isochoric F = diag(1 / (1 - eps), 1 - eps);
- "biaxial": drained, F_yy = 1 - eps with F_xx found per record (secant iterations, each one increment from
  the previous record) so that sigma_xx = -sigma0 within ``LATERAL_TOLERANCE``: the same mixed control for
  both engines.

Writes ``crosscheck-PATH.png`` (stress components and coordination against eps, both engines),
``crosscheck-PATH.csv`` (every record), ``crosscheck-PATH.md`` (the table of differences) and the
force chains of both final states (``chains-PATH-yade.png``, ``chains-PATH-native.png``: the native state
exported into YADE and drawn by ``yade_rev.inspection``) into ``--out``, with the run's ``provenance.json``;
``python3 -m cases.validation cross-checks`` makes docs/validation/cross-checks.md of it.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cases.errors import CaseError
from cases.provenance import Provenance

log = logging.getLogger(__name__)

PATHS = ("isotropic", "shear", "biaxial", "oedometer", "undrained")
LATERAL_TOLERANCE = 2e-3  # |sigma_xx + sigma0| / sigma0 on the drained path
MAX_LATERAL_RUNS = 5


@dataclass(frozen=True)
class Track:
    """Records of one engine: eps (k,), cauchy (k, 2, 2), coordination (k,), runs (k,) REV runs per record;
    ``final`` the last record's state."""

    engine: str
    eps: np.ndarray
    cauchy: np.ndarray
    coordination: np.ndarray
    runs: np.ndarray
    wall_time: float
    final: object = None


def add_parser(sub) -> None:
    """The ``crosscheck`` sub-command of ``python3 -m cases`` (cases/cli.py)."""
    c = sub.add_parser(
        "crosscheck",
        help="YADE vs the native DEM on the same sample and strain path",
        description="Run YADE and the native DEM from the same consolidated sample along one strain path; "
        "write a figure, a CSV and a table of differences into --out.",
    )
    c.add_argument("--discs", type=int, default=100, help="discs in the REV (default 100)")
    c.add_argument("--path", choices=PATHS, default="isotropic")
    c.add_argument("--strain", type=float, default=1e-3, help="final axial strain (default 1e-3)")
    c.add_argument("--records", type=int, default=10, help="increments (records) along the path")
    c.add_argument("--coulomb", choices=("elastic", "total"), default="elastic", help="native Coulomb bound")
    c.add_argument("--out", type=Path, default=Path("runs/crosscheck"))


def target_F(path: str, eps: float, fxx: float | None = None) -> np.ndarray:
    """The deformation gradient of ``path`` at axial strain ``eps`` (``fxx`` for the drained path)."""
    fyy = 1.0 - eps
    fxx = {
        "isotropic": fyy,
        "shear": 1.0 + eps,
        "oedometer": 1.0,
        "undrained": 1.0 / fyy,
        "biaxial": 1.0 if fxx is None else fxx,
    }[path]
    return np.diag([fxx, fyy])


def run_track(rev, path: str, strain: float, n_records: int) -> Track:
    """Load ``rev`` (a Rev or NativeRev) from its reference along ``path`` to ``strain`` in ``n_records``."""
    t0 = time.perf_counter()
    state = rev.reference
    rev.restore(state)
    eps = [0.0]
    sigmas = [np.array(state.cauchy)]
    coordination = [rev.coordination_number()]
    runs = [0]
    sigma0 = rev.spec.sigma0
    fxx, dfxx = 1.0, None
    for k in range(1, n_records + 1):
        e = strain * k / n_records
        if path == "biaxial":
            state, result, n_runs, fxx, dfxx = _drained_record(rev, state, e, fxx, dfxx, sigma0)
        else:
            result, state = rev.advance(state, target_F(path, e) - state.F)
            n_runs = 1
        eps.append(e)
        sigmas.append(np.array(result.cauchy))
        coordination.append(rev.coordination_number())
        runs.append(n_runs)
        log.info("%s %s eps %.2e: sigma %s", rev.spec.engine, path, e, np.round(result.cauchy.ravel(), 1).tolist())
    return Track(
        engine=rev.spec.engine,
        eps=np.array(eps),
        cauchy=np.array(sigmas),
        coordination=np.array(coordination),
        runs=np.array(runs),
        wall_time=time.perf_counter() - t0,
        final=state,
    )


def _drained_record(rev, state, eps, fxx, dfxx, sigma0):
    """One drained record: secant iterations on F_xx until sigma_xx = -sigma0 (each run from ``state``)."""
    guess = fxx + (dfxx if dfxx is not None else 0.0)
    tried: list[tuple[float, float]] = []
    for run in range(1, MAX_LATERAL_RUNS + 1):
        result, new_state = rev.advance(state, target_F("biaxial", eps, guess) - state.F)
        err = (result.cauchy[0, 0] + sigma0) / sigma0
        tried.append((guess, err))
        if abs(err) < LATERAL_TOLERANCE or run == MAX_LATERAL_RUNS:
            break
        if len(tried) == 1:
            # First correction from the affine bound of the lateral stiffness (stiff: a small step).
            c11 = float(rev.affine_stiffness()[0, 0, 0, 0])
            guess = guess - err * sigma0 / max(c11, 1e-12)
        else:
            (g0, e0), (g1, e1) = tried[-2], tried[-1]
            guess = g1 - e1 * (g1 - g0) / (e1 - e0) if e1 != e0 else g1
    rev.restore(new_state)
    return new_state, result, run, guess, guess - fxx


def compare(
    path: str,
    *,
    n_discs: int,
    strain: float,
    n_records: int,
    out: Path,
    coulomb: str = "elastic",
    cache_dir: Path | None = None,
) -> dict:
    """Run both engines, write the figure, the CSV and the table; return the summary numbers.

    The summary: see :func:`differences`, plus ``tracks`` (the two :class:`Track`).
    """
    from yade_rev import RevSpec, make_rev

    if path not in PATHS:
        raise CaseError(f"--path {path!r}: expected one of {PATHS}")
    if not (isinstance(n_discs, int) and n_discs >= 20):
        raise CaseError(f"--discs {n_discs!r}: expected an int >= 20")
    if not (0 < strain < 0.2) or n_records < 1:
        raise CaseError(f"--strain {strain!r} / --records {n_records!r}: expected 0 < strain < 0.2, records >= 1")
    out.mkdir(parents=True, exist_ok=True)
    spec = RevSpec(n_discs=n_discs)
    yade_rev = make_rev(spec, cache_dir)
    native = make_rev(dataclasses.replace(spec, engine="native"), cache_dir, coulomb=coulomb)
    tracks = [run_track(yade_rev, path, strain, n_records), run_track(native, path, strain, n_records)]
    summary = differences(*tracks, spec.sigma0)
    stem = out / f"crosscheck-{path}"
    _write_csv(stem.with_suffix(".csv"), tracks)
    stem.with_suffix(".md").write_text(_table(path, n_discs, coulomb, tracks, summary))
    plot(stem.with_suffix(".png"), path, n_discs, tracks)
    force_chains(yade_rev, native, tracks, out / f"chains-{path}")
    Provenance.now().write(out)
    return dict(summary, tracks=tracks)


def force_chains(yade_rev, native, tracks: list[Track], stem: Path) -> list[Path]:
    """Force-chain pictures of both final states, drawn by YADE's inspection (the native state exported)."""
    from yade_rev import export, inspection

    yade_rev.restore(tracks[0].final)
    paths = [inspection.plot_force_chains(stem.with_name(stem.name + "-yade.png"), sigma0=yade_rev.spec.sigma0)]
    native.restore(tracks[1].final)
    export.scene_from_sample(yade_rev.spec, native.sample())
    paths.append(inspection.plot_force_chains(stem.with_name(stem.name + "-native.png"), sigma0=yade_rev.spec.sigma0))
    yade_rev.restore(yade_rev.reference)
    return paths


def differences(a: Track, b: Track, sigma0: float) -> dict:
    """Per-record differences of b against a: max |sigma_b - sigma_a| over |sigma_a| and over the change.

    ``rel_stress`` (k,) max-entry difference over max |sigma_a|; ``rel_increment`` (k,) over max
    |sigma_a - sigma_a(0)| (nan at the reference); ``coordination`` (k,) b - a.
    """
    diff = np.abs(b.cauchy - a.cauchy).reshape(len(a.eps), -1).max(axis=1)
    scale = np.abs(a.cauchy).reshape(len(a.eps), -1).max(axis=1)
    change = np.abs(a.cauchy - a.cauchy[0]).reshape(len(a.eps), -1).max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel_inc = np.where(change > 1e-9 * sigma0, diff / change, np.nan)
    return {
        "eps": a.eps,
        "rel_stress": diff / scale,
        "rel_increment": rel_inc,
        "coordination": b.coordination - a.coordination,
        "max_rel_stress": float(np.max(diff / scale)),
        "wall_time": (a.wall_time, b.wall_time),
    }


def _write_csv(path: Path, tracks: list[Track]) -> None:
    cols = ["eps"]
    data = [tracks[0].eps]
    for t in tracks:
        for name, (r, c) in (("sxx", (0, 0)), ("syy", (1, 1)), ("sxy", (0, 1))):
            cols.append(f"{t.engine}_{name}")
            data.append(t.cauchy[:, r, c])
        cols += [f"{t.engine}_coordination", f"{t.engine}_runs"]
        data += [t.coordination, t.runs]
    np.savetxt(path, np.column_stack(data), delimiter=",", header=",".join(cols), comments="")


def _table(path: str, n_discs: int, coulomb: str, tracks: list[Track], s: dict) -> str:
    a, b = tracks
    lines = [
        f"# Cross-check YADE vs native DEM: {path}, {n_discs} discs (native Coulomb limit: {coulomb})",
        "",
        f"Wall time: YADE {a.wall_time:.1f} s, native {b.wall_time:.1f} s.",
        "",
        "| eps | YADE sxx | YADE syy | YADE sxy | native sxx | native syy | native sxy | "
        "diff / max abs sigma | diff / max abs dsigma | dZ |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k, e in enumerate(a.eps):
        ya, na = a.cauchy[k], b.cauchy[k]
        inc = s["rel_increment"][k]
        lines.append(
            f"| {e:.2e} | {ya[0, 0]:.5g} | {ya[1, 1]:.5g} | {ya[0, 1]:.4g} | {na[0, 0]:.5g} | {na[1, 1]:.5g} | "
            f"{na[0, 1]:.4g} | {s['rel_stress'][k]:.2%} | {'' if np.isnan(inc) else f'{inc:.2%}'} | "
            f"{s['coordination'][k]:+.3f} |"
        )
    lines += ["", f"Largest difference over max abs sigma: {s['max_rel_stress']:.2%}.", ""]
    return "\n".join(lines)


def plot(path: Path, name: str, n_discs: int, tracks: list[Track]) -> Path:
    """Stress components (in units of |sigma(0)|) and coordination against eps, both engines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"yade": dict(ls="-", marker="o", ms=3), "native": dict(ls="--", marker="x", ms=4)}
    scale = float(np.abs(tracks[0].cauchy[0]).max())
    for t in tracks:
        for label, (r, c), color in (
            ("xx", (0, 0), "tab:blue"),
            ("yy", (1, 1), "tab:red"),
            ("xy", (0, 1), "tab:green"),
        ):
            ax1.plot(t.eps, -t.cauchy[:, r, c] / scale, color=color, label=f"{t.engine} -s{label}", **styles[t.engine])
        ax2.plot(t.eps, t.coordination, color="k", label=t.engine, **styles[t.engine])
    ax1.set_xlabel("eps (axial, compression positive)")
    ax1.set_ylabel("-sigma / |sigma(0)|")
    ax1.legend(fontsize=7, ncol=2)
    ax2.set_xlabel("eps")
    for ax in (ax1, ax2):
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    ax2.set_ylabel("coordination 2 Nc / N")
    ax2.legend(fontsize=8)
    fig.suptitle(f"YADE vs native DEM, {name} path, {n_discs} discs, same consolidated sample", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
