"""Where the Gauss points of a homogeneous test split apart: every material evaluation of a resumed run, logged.

    PYTHONPATH=. /usr/bin/python3 bench/diagnosis/split.py RUN_FOLDER OUT CASE [cases run options, e.g. --workers 2]

RUN_FOLDER is a run folder, finished or interrupted (``.partial``), whose checkpoint sits before the steps
to look at (a run interrupted after the step, checkpoint_every = 5; or a branch of one, bench/diagnosis/branch.py).
It is copied to OUT.partial and resumed as ``cases run CASE --resume`` (CASE: RUN_FOLDER/config.toml, or for a
branch its case name and ``--set`` options) with fem at DEBUG level (every iterate's residual, trust-region
shortening) and, per material evaluation: how many distinct F the Gauss points have and how far apart (spread of
F, of P over |P|), the largest and smallest |F - F_committed|; and for each tangent taken at the committed state
(the predictor's), the least over directions N of det Q(N), Q_ik = A_iJkL N_J N_L (the acoustic tensor:
negative when the tangent is not elliptic), over |A|^2. RUN_FOLDER is not touched. Section 12 of
bench/diagnosis/README.md.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np

from bench.diagnosis.replay import replay
from fem.discretisation import Discretisation

log = logging.getLogger("diagnosis.split")
DIRECTIONS = np.linspace(0.0, np.pi, 721)


def least_acoustic_determinant(A: np.ndarray) -> tuple[float, float]:
    """min over directions of det Q(N) / |A|^2 for one tangent A (2, 2, 2, 2), and that direction (deg)."""
    N = np.stack([np.cos(DIRECTIONS), np.sin(DIRECTIONS)], axis=1)
    det = np.linalg.det(np.einsum("iJkL,tJ,tL->tik", A, N, N))
    worst = int(det.argmin())
    return float(det[worst] / np.abs(A).max() ** 2), float(np.degrees(DIRECTIONS[worst]))


def _logged(evaluate):
    def wrapped(self, u, tangent):
        ev = evaluate(self, u, tangent)
        F, P = ev.F, ev.P
        committed = getattr(self.problem.material, "committed_F", None)
        dF = np.abs(F - committed).max(axis=(1, 2)) if committed is not None else np.full(len(F), np.nan)
        distinct = len({F[g].tobytes() for g in range(len(F))})
        log.info(
            "evaluation %d (tangent %s): %d distinct F, spread of F %.2e, of P / |P| %.2e; |dF| %.2e (GP %d) to %.2e",
            self.evaluations, tangent, distinct, np.abs(F - F.mean(axis=0)).max(),
            np.abs(P - P.mean(axis=0)).max() / np.abs(P).max(), dF.max(), int(dF.argmax()), dF.min(),
        )  # fmt: skip
        if tangent and ev.A is not None and dF.max() == 0.0:
            det, angle = least_acoustic_determinant(ev.A[0])
            log.info(
                "  tangent at the committed state: |A| %.3e, least det Q / |A|^2 %+.3e at %.1f deg%s",
                np.abs(ev.A[0]).max(), det, angle, "" if det > 0 else " (not elliptic)",
            )  # fmt: skip
        return ev

    return wrapped


def main(argv: list[str]) -> int:
    Discretisation.evaluate = _logged(Discretisation.evaluate)
    return replay(Path(argv[0]), Path(argv[1]), argv[2], argv[3:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
