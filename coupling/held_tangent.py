"""The tangent DemMaterial holds from iterate to iterate and from step to step ("modified", "lagged", "secant").

"modified" keeps the step's first measured tangent for the rest of the step; "lagged" keeps it for
tangent.LAGGED_STEPS steps; "secant" keeps it across steps and Broyden-updates it from every evaluation (each
trial of a step is one more sample of dF -> P from the same committed states), and with ``step_chord`` once more
at each commit by the step's chord. What survives a commit is a checkpoint's ``material`` (``memory()``).
"""

from __future__ import annotations

import numpy as np

from coupling import tangent as tangents
from coupling.errors import CouplingSettingsError

HOLDING = ("modified", "lagged", "secant")


class HeldTangent:
    """The held tangent (n_gp, 2, 2, 2, 2) or None, its age in steps, and the secant strategy's samples.

    memory: a checkpoint's arrays (``memory()``), to resume bitwise; empty for a fresh run.
    """

    def __init__(self, strategy: str, n_gauss_points: int, step_chord: bool, memory: dict[str, np.ndarray]):
        shapes = {"tangent": (n_gauss_points, 2, 2, 2, 2), "committed_P": (n_gauss_points, 2, 2)}
        for name, shape in shapes.items():
            if name in memory and np.shape(memory[name]) != shape:
                raise CouplingSettingsError(
                    f"tangent_memory[{name!r}] has shape {np.shape(memory[name])}, expected {shape}"
                )
        self.strategy = strategy
        self.step_chord = bool(step_chord)
        self.age = int(memory.get("tangent_age", 0))
        self.tangent: np.ndarray | None = np.array(memory["tangent"], dtype=float) if "tangent" in memory else None
        self._committed_P = np.array(memory["committed_P"], dtype=float) if "committed_P" in memory else None
        # "secant": the last evaluation's (increments, P), where the next Broyden update starts
        self._last_sample = self._committed_start()
        self._step_start_P: np.ndarray | None = None  # P (n_gp, 2, 2) of this step's zero-increment trial

    @property
    def reusing(self) -> bool:
        """Whether the next tangent asked for is the held one (no perturbation runs)."""
        return self.strategy in HOLDING and self.tangent is not None

    @property
    def from_earlier_step(self) -> bool:
        """Whether the held tangent was measured in an earlier step (age >= 1), not in this one."""
        return self.reusing and self.age > 0

    def learn(self, increments: np.ndarray, P: np.ndarray) -> None:
        """The "secant" strategy's update from one evaluation (stress-only ones too; increments, P: (n_gp, 2, 2)):
        Broyden's update makes the held tangent agree with the change from the previous sample."""
        if self.strategy != "secant":
            return
        if self.tangent is not None and self._last_sample is not None:
            last_increments, last_P = self._last_sample
            self.tangent = tangents.secant_update(self.tangent, increments - last_increments, P - last_P)
        self._last_sample = (increments, P)
        if not np.any(increments):
            self._step_start_P = P

    def measured(self, A: np.ndarray) -> None:
        """A freshly measured tangent (n_gp, 2, 2, 2, 2): held from now on by the strategies that hold one."""
        if self.strategy in HOLDING:
            self.tangent, self.age = A, 0

    def commit(self, increments: np.ndarray, P: np.ndarray) -> None:
        """The committed increments and P (n_gp, 2, 2): the step's chord (step_chord), the next step's first
        sample, and the held tangent dropped where its strategy keeps it no longer."""
        self.age += 1
        if self.step_chord:
            self._update_by_chord(increments, P)
        # The next step's samples start from the committed states: increment zero, the committed P.
        self._committed_P = P
        self._last_sample = self._committed_start()
        if self.strategy == "secant":
            return
        if self.strategy != "lagged" or self.age >= tangents.LAGGED_STEPS:
            self.tangent = None

    def _update_by_chord(self, increments: np.ndarray, P: np.ndarray) -> None:
        """step_chord: the held tangent made to map the committed increments onto the step's change of P, from
        its start (the zero-increment trial, else the committed P) to the committed one."""
        start = self._step_start_P if self._step_start_P is not None else self._committed_P
        self._step_start_P = None
        if self.tangent is None or start is None:
            return
        self.tangent = tangents.secant_update(self.tangent, increments, P - start)

    def forget(self) -> bool:
        """Drop the held tangent; whether one was held. The next one is measured afresh."""
        held, self.tangent = self.tangent is not None, None
        return held

    def revert(self) -> None:
        """A step cut: the held tangent dropped, the samples back at the committed states."""
        self.forget()
        self._last_sample = self._committed_start()

    def memory(self) -> dict[str, np.ndarray]:
        """The held tangent (n_gp, 2, 2, 2, 2), its age in steps, and the committed stress (n_gp, 2, 2) the next
        secant update starts from (what a commit leaves; the constructor's ``memory``)."""
        memory = {"tangent_age": np.array(self.age)}
        if self.tangent is not None:
            memory["tangent"] = np.array(self.tangent)
        if self._committed_P is not None:
            memory["committed_P"] = np.array(self._committed_P)
        return memory

    def _committed_start(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The sample of the committed states, (zero increments, committed P), once a P is committed."""
        if self._committed_P is None:
            return None
        return np.zeros_like(self._committed_P), self._committed_P
