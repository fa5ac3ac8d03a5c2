"""The relaxation after an increment, shared by the YADE and native engines, and the stress noise it measures.

After the loading steps the sample relaxes at velGrad = 0 for ``min_relax_steps``, then in blocks of
``RELAX_CHECK_EVERY`` steps until the unbalanced-force ratio is below ``relax_tolerance`` (at most
``max_relax_steps``). On the way the first Piola-Kirchhoff stress is read every ``NOISE_EVERY`` steps of the
first phase and after every block of the second; the half-range of the last ``NOISE_SAMPLES`` readings,
per component, is the *stress noise* of the run: how much the relaxed stress still moves over its last
~100 steps, the scale below which Newton's corrections are noise (fem.NewtonSettings.floor_multiple).
Reading the stress changes nothing in the scene: the trajectory is the same bits as without it.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from yade_rev.spec import QuasiStatic

log = logging.getLogger(__name__)

RELAX_CHECK_EVERY = 10
#: Steps between stress readings in the first phase (min_relax_steps = 100: five readings).
NOISE_EVERY = 20
#: Readings whose half-range is the noise (the last ~100 steps of the default relaxation).
NOISE_SAMPLES = 5


@dataclass(frozen=True)
class Relaxation:
    """What a relaxation did: steps, the final unbalanced-force ratio, the stress noise (2, 2) (zeros when
    fewer than two readings were taken)."""

    steps: int
    unbalanced: float
    noise: np.ndarray


def relax(
    qs: QuasiStatic,
    run: Callable[[int], None],
    unbalanced: Callable[[], float],
    first_piola: Callable[[], np.ndarray],
    engine: str = "",
) -> Relaxation:
    """Relax the live sample as ``qs`` says: ``run(n)`` advances n steps at velGrad = 0, ``unbalanced()``
    and ``first_piola()`` (2, 2) read it. ``max_relax_steps = 0``: no step, no noise measured."""
    if not qs.relaxes:
        return Relaxation(0, unbalanced(), np.zeros((2, 2)))
    readings: deque[np.ndarray] = deque(maxlen=NOISE_SAMPLES)
    done = 0
    while done < qs.min_relax_steps:
        block = min(NOISE_EVERY, qs.min_relax_steps - done)
        run(block)
        done += block
        readings.append(first_piola())
    unb = unbalanced()
    while unb > qs.relax_tolerance and done < qs.max_relax_steps:
        run(RELAX_CHECK_EVERY)
        done += RELAX_CHECK_EVERY
        readings.append(first_piola())
        unb = unbalanced()
    if unb > qs.relax_tolerance:
        log.warning(
            "%srelaxation stopped at max_relax_steps = %d with unbalanced %.2e > %.2e",
            engine, qs.max_relax_steps, unb, qs.relax_tolerance,
        )  # fmt: skip
    return Relaxation(done, unb, stress_noise(list(readings)))


def stress_noise(readings: list[np.ndarray]) -> np.ndarray:
    """Half the range of the readings (each (2, 2)) per component; zeros for fewer than two."""
    if len(readings) < 2:
        return np.zeros((2, 2))
    stacked = np.stack(readings)
    return 0.5 * (stacked.max(axis=0) - stacked.min(axis=0))
