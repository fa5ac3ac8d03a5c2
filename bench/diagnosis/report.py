"""Text report of recorded Newton attempts (bench/diagnosis/instrument.py): one block per attempt."""

from __future__ import annotations

import numpy as np

from bench.diagnosis.instrument import Attempt, Recorder

# Free DOFs of the quick/paper rough quarter grouped by where they sit (node sets of fem.mesh.rectangle).
GROUPS = ("left", "bottom", "right")


def node_groups(mesh, free: np.ndarray) -> dict[str, np.ndarray]:
    """Indices into the free DOFs per group: the pressure side, the symmetry sides, the row under the
    platen (the nodes next to the top that are not on a side) and the interior."""
    node = free // 2
    on = {name: np.isin(node, mesh.node_sets[name]) for name in GROUPS}
    y = mesh.nodes[node, 1]
    below_top = np.isclose(y, np.unique(mesh.nodes[:, 1])[-2]) & ~on["left"] & ~on["right"]
    groups = {
        "left (pressure)": on["left"],
        "bottom-left corner": np.isin(node, mesh.node_sets["bottom-left"]),
        "bottom": on["bottom"] & ~on["left"],
        "right": on["right"],
        "row under platen": below_top,
    }
    groups["interior"] = ~np.any(np.stack([on[g] for g in GROUPS] + [below_top]), axis=0)
    return {name: np.flatnonzero(mask) for name, mask in groups.items()}


def largest_increment(attempt: Attempt, F: np.ndarray) -> tuple[int, float]:
    """The Gauss point asked for the largest |dF| (max entry of F - F_committed) and that |dF|."""
    dF = np.abs(F - attempt.committed_F).reshape(len(F), -1).max(axis=1)
    g = int(dF.argmax())
    return g, float(dF[g])


def describe(recorder: Recorder, attempt: Attempt, X_gauss: np.ndarray) -> list[str]:
    """Lines describing one attempt: per iterate residual, |dF|, line search and the split."""
    disc = recorder.disc
    groups = node_groups(disc.mesh, disc.bc.free)
    lines = [f"attempt to lam={attempt.lam:.6g} (increment {attempt.increment:.4g}): {attempt.outcome}"
             f"  [{attempt.wall_time:.0f} s]"]  # fmt: skip
    for k, it in enumerate(attempt.iterates):
        g, dF = largest_increment(attempt, it.F)
        line = f"  it {k:2d}: residual {it.residual:.3e}  max|dF| {dF:.2e} at GP {g} {X_gauss[g].round(3).tolist()}"
        if np.isfinite(it.step_length):
            trials = " ".join(f"s={s:.3g}:g/g0={q:+.2f},r={r:.2e}" for s, q, r in it.trials)
            line += f"\n         line search -> s={it.step_length:.3g} ({trials})"
        lines.append(line)
        if k + 1 < len(attempt.iterates) and it.K is not None and it.A is not None:
            lines.extend(_split_lines(recorder.split(attempt, k), groups))
    if attempt.failed_F is not None:
        g, dF = largest_increment(attempt, attempt.failed_F)
        lines.append(f"  refused iterate: GP {g} {X_gauss[g].round(3).tolist()} asked |dF| = {dF:.3e}")
    return lines


def _split_lines(split: dict, groups: dict[str, np.ndarray]) -> list[str]:
    order = np.argsort(split["per_gp"])[::-1][:3]
    top = ", ".join(f"GP{g} {split['per_gp'][g]:.2e} (dF corr {split['dF_correction'][g]:.1e})" for g in order)
    r1 = split["r1_vector"]
    shares = ", ".join(f"{name} {np.linalg.norm(r1[idx]):.1e}" for name, idx in groups.items() if len(idx))
    return [
        f"         next r {split['r1']:.3e} = linear model {split['linear_model']:.2e} + Gauss points "
        f"{split['gauss_points']:.2e} + load {split['load']:.2e} (closure {split['closure']:.0e})",
        f"         largest GP linearisation errors: {top}",
        f"         next r by DOF group: {shares}",
    ]
