"""``python3 -m cases inspect RUN_FOLDER VIEW [options]`` and ``python3 -m cases branch RUN_FOLDER OUT``.

``inspect`` looks into a run folder through one of its views (``VIEWS``, one line each in ``cases inspect
--help``; a view's options in ``cases inspect RUN_FOLDER VIEW --help``). ``branch`` starts a new run at a
run's checkpoint with other settings: resuming refuses other settings (a resumed run is the run its
settings make from the start), so a branch writes the run's records and checkpoint under the new settings
into OUT.partial, which ``cases run ... --resume`` then continues.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
from pathlib import Path

from cases import inspect_band, inspect_selective, inspect_steps
from cases.config import config_text, load_case
from cases.errors import CaseError, RunFolderError
from cases.inspect_folder import View, read, run_file
from cases.inspect_rerun import VIEWS as RERUN_VIEWS
from cases.inspect_revs import VIEWS as REV_VIEWS
from cases.inspect_runs import VIEWS as RUNS_VIEWS
from cases.run_folder import CONFIG, coupling_config, staging_dir
from coupling.runfile import write_run

VIEWS: dict[str, View] = {
    view.name: view
    for view in (
        *inspect_steps.VIEWS,
        *REV_VIEWS,
        *RERUN_VIEWS,
        *RUNS_VIEWS,
        *inspect_selective.VIEWS,
        *inspect_band.VIEWS,
    )
}


def add_parsers(sub) -> None:
    """The ``inspect`` and ``branch`` commands of ``python3 -m cases``."""
    listing = "\n".join(f"  {view.name:<8} {view.summary}" for view in VIEWS.values())
    inspect = sub.add_parser(
        "inspect",
        help=f"look into a run folder: {', '.join(VIEWS)}",
        description="Look into a run folder (its run.h5, config.toml and checkpoint) through one view.",
        epilog=f"views:\n{listing}\n\nA view's options: python3 -m cases inspect RUN_FOLDER VIEW --help",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    inspect.add_argument("run_dir", type=Path, metavar="RUN_FOLDER")
    inspect.add_argument("view", metavar="VIEW", help="one of: " + ", ".join(VIEWS))
    inspect.add_argument("options", nargs=argparse.REMAINDER, help="the view's options")
    branch = sub.add_parser(
        "branch",
        help="a new run folder at a run's checkpoint, with other settings, to resume",
        description=(
            "Write RUN_FOLDER's records and checkpoint with the settings changed by --set (and --preset) into "
            "OUT.partial, then continue it with `python3 -m cases run OUT.partial/config.toml --resume --out OUT`. "
            "The branch is not the run its settings would make from the start: the steps before the checkpoint "
            "were made with the old ones."
        ),
    )
    branch.add_argument("run_dir", type=Path, metavar="RUN_FOLDER")
    branch.add_argument("out", type=Path, metavar="OUT")
    branch.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    branch.add_argument("--preset", help="a [presets.NAME] table of the run's case, applied first")


def inspect(args: argparse.Namespace) -> list[str]:
    """The lines of ``cases inspect``: the view's, on the run folder."""
    view = VIEWS.get(args.view)
    if view is None:
        raise CaseError(f"inspect: unknown view {args.view!r}: expected one of {', '.join(VIEWS)}")
    run_file(args.run_dir)
    parser = argparse.ArgumentParser(
        prog=f"python3 -m cases inspect RUN_FOLDER {view.name}", description=view.description
    )
    view.options(parser)
    return view.show(args.run_dir, parser.parse_args(args.options))


def branch(args: argparse.Namespace) -> list[str]:
    """Write the branch (see the module's docstring); the lines that say how to continue it."""

    source = args.run_dir
    run_file(source)
    if not (source / CONFIG).is_file():
        raise RunFolderError(f"{source}: no {CONFIG} (not a run folder of `python3 -m cases run`)")
    case = load_case(source / CONFIG, preset=args.preset, overrides=args.overrides)
    out = Path(args.out)
    stage = staging_dir(out)
    if stage.exists() or out.exists():
        raise RunFolderError(f"branch: {out} (or {stage}) exists: choose another folder")
    data = read(source, checkpoint=True)
    if data.checkpoint is None:
        raise RunFolderError(f"{source}: run.h5 has no checkpoint to branch from")
    stage.mkdir(parents=True)
    (stage / CONFIG).write_text(config_text(case))
    branched = dataclasses.replace(data, config=coupling_config(case), status="interrupted", message="")
    write_run(stage / "run.h5", branched)
    if (source / "direct.h5").is_file():
        shutil.copy2(source / "direct.h5", stage / "direct.h5")
    return [
        f"branch: {stage} at step {data.checkpoint.step} of {source}, settings changed: "
        + (", ".join(args.overrides) or "none") + (f" (preset {args.preset})" if args.preset else ""),
        f"continue it with: python3 -m cases run {stage / CONFIG} --resume --out {out}",
    ]  # fmt: skip
