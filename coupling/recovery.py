"""Worker recovery: a worker process that dies is replaced, and its Gauss points come back from their
committed states, which the driver keeps (a copy taken at every commit).

Only pools that can start a worker anew (``ProcessPool.replace``) recover; for the others (in-process,
MPI: a dead rank stops the job) a dead worker stops the run with its last checkpoint. The evaluation
during which a worker died is sent again to every worker: the live ones answer from their trial cache
(no REV run), the new one computes its points from their committed states, so the results are the ones
an uninterrupted run gives (every REV run starts from a restored state: bitwise, up to YADE's rare
round-off alternative). A worker that dies again on the same evaluation, MAX_REPLACEMENTS times, stops the
run naming its Gauss points and the largest increment they were asked for.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from coupling.errors import WorkerDied, WorkerError
from coupling.protocol import Evaluate, Setup

log = logging.getLogger(__name__)

#: Replacements of one worker for one evaluation before the run stops.
MAX_REPLACEMENTS = 2


class Recovery:
    """The pool seen through its worker recovery (see the module docstring).

    setups: the Setup message of each worker (what a replacement starts from before any commit).
    """

    def __init__(self, pool, setups: list[Setup]):
        self.pool = pool
        self.enabled = callable(getattr(pool, "replace", None))
        self._setups = list(setups)
        self._committed: tuple[dict[int, str], dict[str, bytes]] | None = None
        self._last: list | None = None
        self.replacements = 0

    @property
    def committed_states(self) -> tuple[dict[int, str], dict[str, bytes]] | None:
        """The committed key of every Gauss point and the states' bytes, as of the last commit (or None)."""
        return self._committed

    def evaluate(self, messages: list[Evaluate | None]) -> list:
        """pool.evaluate(messages), replacing a worker that dies and sending the evaluation again."""
        self._last = messages
        for attempt in range(MAX_REPLACEMENTS + 1):
            try:
                return self.pool.evaluate(messages)
            except WorkerDied as died:
                if not self.enabled or attempt == MAX_REPLACEMENTS:
                    raise self._gave_up(died, messages[died.worker], attempt) from None
                log.warning("worker %d %s; replacing it and evaluating again", died.worker, str(died).split(": ", 1)[1])
                self._replace(died.worker)
        raise AssertionError("unreachable")

    def commit(self, export) -> None:
        """pool.commit(); a worker dead meanwhile is replaced, evaluated again and committed; then the
        committed states are copied (``export``: the material's export of every worker's states)."""
        try:
            self.pool.commit()
        except WorkerDied as died:
            if not self.enabled or self._last is None:
                raise
            log.warning("worker %d died while committing; replacing it", died.worker)
            self._replace(died.worker)
            only = [m if w == died.worker else None for w, m in enumerate(self._last)]
            self.pool.evaluate(only)
            self.pool.commit()  # the others' commit of nothing changes nothing
        if self.enabled:
            self._committed = export()

    def _replace(self, worker: int) -> None:
        self.pool.replace(worker)
        setup = self._setups[worker]
        if self._committed is not None:
            keys = {g: self._committed[0][g] for g in setup.gauss_points}
            states = {key: self._committed[1][key] for key in set(keys.values())}
            setup = dataclasses.replace(setup, keys=keys, states=states)
        self.pool.setup([setup if w == worker else None for w in range(self.pool.n_workers)])
        self.replacements += 1

    @staticmethod
    def _gave_up(died: WorkerDied, message: Evaluate | None, attempt: int) -> WorkerError:
        if message is None:
            return WorkerError(died.worker, f"{str(died).split(': ', 1)[1]} (not recoverable with this pool)")
        largest = float(np.abs(message.increments).max()) if len(message.increments) else 0.0
        return WorkerError(
            died.worker,
            f"died {attempt + 1} time(s) on one evaluation of Gauss points {list(message.gauss_points)} "
            f"(largest |dF| {largest:.3g}); the run stops with its last checkpoint",
        )
