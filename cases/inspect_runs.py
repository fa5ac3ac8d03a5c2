"""The ``runs`` view of ``cases inspect``: where a run's REV runs go, per Gauss point and committed step.

It reruns steps of the run's case (as the ``newton`` view does: in memory, from the checkpoint or the
start) and gives every REV run and DEM step to what asked for it. The pool's timing hook reports each
evaluation's runs and DEM steps; the solver's observer says, right after, what the evaluation was for:

- predictor: the predictor's evaluation, with its tangent: the tangent predictor's at the committed state
  (no run), or, with predictor "nearer", the extrapolated start's before its one correction;
- iterates: Newton's iterates (their stress, and their tangent unless it is asked on demand);
- tangents on demand: the tangent of an iterate evaluated only when its correction is computed;
- line-search trials: the stress-only trials along a correction that the line search did not take (the
  trial it takes is the next iterate's stress, which the material then answers from its cache: it counts
  under iterates);
- failed attempts: everything an attempt did that ended in a cut, a fresh-tangent retry or a stabilised
  retry (the work the step threw away);
- outside attempts: evaluations between the attempts (the start's, a step's records).

Settling windows at rest and the perturbations of a tangent run inside the evaluation they belong to and
are counted there; identical points computed once (dedupe) count once. The counts are divided by the Gauss
points and the committed steps of the rerun: the cost per point and step, which a Newton whose tangent is
right keeps near two or three stress runs plus one tangent.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from cases.build import make_mesh
from cases.inspect_folder import View, case_of
from cases.inspect_rerun import rerun, rerun_options
from coupling.exchange import PoolCall
from fem.observer import AttemptEnded, AttemptStarted, IterateEvaluated, LinearSolve, LineSearchTrial, StepLength

#: The categories of the ledger, in the order the view prints them.
CATEGORIES = (
    "predictor",
    "iterates",
    "tangents on demand",
    "line-search trials",
    "failed attempts",
    "outside attempts",
)


@dataclass
class RunLedger:
    """Both hooks at once: ``timing`` takes the pool's calls, ``notify`` the solver's events. The evaluations
    since the last event are given to the category that event names; an attempt's runs are held until it
    ends and go to "failed attempts" if it failed. ``runs`` and ``dem_steps``: category -> count."""

    runs: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CATEGORIES, 0))
    dem_steps: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CATEGORIES, 0))
    _pending: list[PoolCall] = field(default_factory=list)
    _attempt: list[tuple[str, int, int]] | None = None
    _trials: list[tuple[float, int, int]] = field(default_factory=list)  # (s, runs, DEM steps) until a step is taken

    def timing(self, call: PoolCall) -> None:
        if call.name == "evaluate":
            self._pending.append(call)

    def notify(self, event) -> None:
        if isinstance(event, AttemptStarted):
            self._charge("outside attempts")
            self._attempt = []
        elif isinstance(event, IterateEvaluated):
            self._charge("predictor" if event.predictor else "iterates")
        elif isinstance(event, LinearSolve):
            self._charge("tangents on demand")
        elif isinstance(event, LineSearchTrial):
            self._trials += [(event.s, sum(call.runs), sum(call.dem_steps)) for call in self._pending]
            self._pending = []
        elif isinstance(event, StepLength):
            self._settle_trials(event.step_length)
        elif isinstance(event, AttemptEnded):
            self._charge("iterates")  # a failed evaluation ends the attempt without an iterate
            self._settle_trials(float("nan"))
            for category, runs, steps in self._attempt or ():
                self._add(category if event.succeeded else "failed attempts", runs, steps)
            self._attempt = None

    def close(self) -> None:
        """Give what is still pending (evaluations after the last attempt) to "outside attempts"."""
        self._charge("outside attempts")

    def _settle_trials(self, taken: float) -> None:
        """The trials of the step just taken: the one at the length taken counts as the next iterate's."""
        for s, runs, steps in self._trials:
            category = "iterates" if s == taken else "line-search trials"
            if self._attempt is None:
                self._add(category, runs, steps)
            else:
                self._attempt.append((category, runs, steps))
        self._trials = []

    def _charge(self, category: str) -> None:
        for call in self._pending:
            if self._attempt is None:
                self._add("outside attempts", sum(call.runs), sum(call.dem_steps))
            else:
                self._attempt.append((category, sum(call.runs), sum(call.dem_steps)))
        self._pending = []

    def _add(self, category: str, runs: int, steps: int) -> None:
        self.runs[category] += runs
        self.dem_steps[category] += steps


def show_runs(folder: Path, options: argparse.Namespace) -> list[str]:
    """Reruns --steps steps and shows, per category (see the module), the REV runs and DEM steps, in all,
    per Gauss point and committed step, and as a share of the rerun's."""

    ledger = RunLedger()
    done = rerun(folder, options, options.steps, observer=ledger, timing=ledger.timing)
    ledger.close()
    n_gp, n_steps = make_mesh(case_of(folder)).n_gauss_points, max(len(done.records), 1)
    total_runs, total_steps = sum(ledger.runs.values()), sum(ledger.dem_steps.values())
    lines = [
        f"{folder}: {len(done.records)} committed step(s) rerun from the {options.start} in {done.wall_time:.1f} s, "
        f"{n_gp} Gauss points",
        f"  {'':<20} {'REV runs':>9} {'per GP and step':>16} {'share':>7} {'DEM steps':>11} {'share':>7}",
    ]
    for category in CATEGORIES:
        runs, steps = ledger.runs[category], ledger.dem_steps[category]
        lines.append(
            f"  {category:<20} {runs:9d} {runs / (n_gp * n_steps):16.2f} {_share(runs, total_runs):>7} "
            f"{steps:11d} {_share(steps, total_steps):>7}"
        )
    lines.append(f"  {'all':<20} {total_runs:9d} {total_runs / (n_gp * n_steps):16.2f} {'':>7} {total_steps:11d}")
    if done.stopped:
        lines.append(f"  ({done.stopped})")
    return lines


def _share(part: int, whole: int) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "-"


def _runs_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=3, help="steps to rerun (default 3)")
    rerun_options(parser, "start")


VIEWS = (
    View("runs", "rerun steps: where the REV runs go per Gauss point and step (predictor, iterates, searches...)",
         _runs_options, show_runs),
)  # fmt: skip
