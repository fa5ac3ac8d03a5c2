"""Prototype, diagnosis only: a stalling attempt whose best iterate could be kept stops backtracking.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/short_search_on_stall.py [--trials N] run CASE ... --out OUT

The arguments after the options are those of ``python3 -m cases``. In this (the FEM) process fem's residual
line search is patched: from an iterate that made no STALL_PROGRESS progress (fem.acceptance) in an attempt
whose best iterate so far is one it could keep (``FloorAcceptance.fallback()``), the line search tries at most
N step lengths (default 1: the trust region's; 2: also half of it) and takes the best of them, instead of
halving up to ``line_search_max`` times. The stall rule itself is unchanged: the attempt still runs until
``stall_iterations`` iterates pass without progress. Each shortened search is counted in the run log (logger
``bench.diagnosis.short_search_on_stall``). Measured in bench/diagnosis/README.md, section 17: with N = 2,
16 % fewer REV runs on the rough quick case and 54 % on a branch of the fine localising run, but the coarse
localising run with it from the start stopped at 2.80 % (at a state where the shipped rule stops too): not
adopted until both rules are compared on other specimens.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys

from cases.cli import main as cases_main
from fem import acceptance, newton

log = logging.getLogger("bench.diagnosis.short_search_on_stall")
_observe, _search = acceptance.FloorAcceptance.observe, newton.residual_line_search
_state = {"stalling": False, "count": 0, "trials": 1}


def _observe_patched(self, k, iterate, residuals, energies):
    outcome = _observe(self, k, iterate, residuals, energies)
    _state["stalling"] = k > self.progress_iterate and self.fallback() is not None
    return outcome


def _search_patched(system, settings, x, mu, dx, mu_new, residual, s=1.0):
    if not _state["stalling"]:
        return _search(system, settings, x, mu, dx, mu_new, residual, s)
    _state["count"] += 1
    trials = _state["trials"]
    log.info("shortened line search %d (residual %.3e, %d trial(s))", _state["count"], residual, trials)
    short = dataclasses.replace(settings, line_search_max=min(trials, settings.line_search_max))
    return _search(system, short, x, mu, dx, mu_new, residual, s)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--trials", type=int, default=1)
    options, rest = parser.parse_known_args(sys.argv[1:])
    _state["trials"] = options.trials
    acceptance.FloorAcceptance.observe = _observe_patched
    newton.residual_line_search = _search_patched
    sys.exit(cases_main(rest))
