"""The force chains of one Gauss point's REV from a run folder: ``python3 -m cases plot RUN --gauss-point N``.

The picture is of the point's committed REV state at the run's checkpoint (run.h5 ``checkpoint/states``, the
last checkpointed step), restored into YADE as ``cases inspect``'s rerun views do; nothing is run. A native-DEM
run's state is drawn through its YADE twin (yade_rev.export), as ``cases crosscheck`` does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cases.errors import CaseError, RunFolderError
from cases.inspect_folder import case_of, read

FILE_PATTERN = "force-chains-gp-{gp}.png"


def plot_gauss_point(folder: Path, gp: int, *, trust_states: bool = False) -> Path:
    """Draw Gauss point ``gp``'s committed REV at the run's checkpoint into ``folder/force-chains-gp-<gp>.png``;
    CaseError for a point the run does not have, RunFolderError for a run whose checkpoint holds no states."""
    from cases.inspect_revs import revs_of
    from yade_rev import RevState, inspection

    folder = Path(folder)
    run = read(folder, checkpoint=True)
    checkpoint = run.checkpoint
    if checkpoint is None or not checkpoint.keys or not checkpoint.states:
        raise RunFolderError(
            f"{folder}: run.h5 holds no checkpoint with REV states (the run stopped before its first step was "
            "saved): no force chains to draw"
        )
    n_gp = len(checkpoint.keys)
    if not 0 <= gp < n_gp:
        raise CaseError(f"--gauss-point {gp}: the run has Gauss points 0 to {n_gp - 1}")
    case = case_of(folder)
    state = RevState.from_bytes(checkpoint.states[checkpoint.keys[gp]], trust=trust_states)
    rev = revs_of(case, n_gp)(state.spec_key)
    rev.restore(state)
    if hasattr(rev, "sample"):  # the native engine: its sample drawn as a YADE scene
        from yade_rev import export

        export.scene_from_sample(rev.spec, rev.sample())
    step = checkpoint.step
    heading = f"Gauss point {gp}, step {step} (load factor {_load_factor(run, step):.4g})" + _measures(run, gp, step)
    return inspection.plot_force_chains(
        folder / FILE_PATTERN.format(gp=gp), sigma0=case.rev_spec.sigma0, heading=heading
    )


def _load_factor(run, step: int) -> float:
    steps, load = run.column("step"), run.column("load_factor")
    rows = np.flatnonzero(steps == step) if steps is not None else []
    return float(load[rows[-1]]) if len(rows) else float("nan")


def _measures(run, gp: int, step: int) -> str:
    """The point's recorded micro measures at ``step`` for the title ("" when run.h5 has none)."""
    fields, steps = run.micro_fields(), run.column("step")
    rows = np.flatnonzero(steps == step) if steps is not None else []
    if not len(rows) or "coordination" not in fields:
        return ""
    row = rows[-1]
    return (
        f"\ne {fields['void_ratio'][row, gp]:.3f}, z {fields['coordination'][row, gp]:.2f}, fabric anisotropy "
        f"{fields['fabric_anisotropy'][row, gp]:.3f} at {fields['fabric_direction'][row, gp]:.0f} deg, sliding "
        f"{fields['sliding_fraction'][row, gp]:.1%}"
    )
