"""Prototype, diagnosis only: a stalled attempt keeps its best iterate at the first rise, not 4 iterates later.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/stall_on_rise.py run CASE [--resume --trust-states] --out OUT ...

The arguments are those of ``python3 -m cases``. fem.acceptance.FloorAcceptance is patched in this (the FEM)
process: an attempt whose iterate k (after the first one observed) has a residual at or above iterate
k - 1's (the residual line search found no decrease along the last correction) stops as stalled when its best
iterate so far is one the attempt could keep (``fallback()``), instead of running on until
``stall_iterations`` iterates pass without 10 % progress. Each such stop is logged (logger
``bench.diagnosis.stall_on_rise``, in the run log). Measured in bench/diagnosis/README.md, section 16: 21 %
fewer REV runs on the rough quick case and 32 % on a branch of the fine localising run, but the coarse
localising run with it from the start kept almost three times the steps at their best iterate and stopped at
3.57 % (the shipped rule: complete to 5 %): not adopted.
"""

from __future__ import annotations

import logging
import sys

from cases.cli import main as cases_main
from fem import acceptance
from fem.newton import Outcome

log = logging.getLogger("bench.diagnosis.stall_on_rise")
_observe, _reset = acceptance.FloorAcceptance.observe, acceptance.FloorAcceptance.reset


def _reset_patched(self) -> None:
    _reset(self)
    self.first_observed = None


def _observe_patched(self, k, iterate, residuals, energies):
    outcome = _observe(self, k, iterate, residuals, energies)
    if outcome is Outcome.STALLED:
        return outcome
    first = getattr(self, "first_observed", None)
    if first is None:
        self.first_observed = first = k
    if k > first and iterate.residual >= residuals[-1] and self.fallback() is not None:
        log.warning(
            "stalled on a rise at iterate %d (%.3e >= %.3e), best %.3e at iterate %d",
            k, iterate.residual, residuals[-1], self.best.residual, self.best.iterate,
        )  # fmt: skip
        return Outcome.STALLED
    return outcome


if __name__ == "__main__":
    acceptance.FloorAcceptance.reset = _reset_patched
    acceptance.FloorAcceptance.observe = _observe_patched
    sys.exit(cases_main(sys.argv[1:]))
