"""Identical Gauss points get identical answers whichever worker computed them (coupling.identity).

YADE-free: a pool of two 'workers' whose second one answers 1e-10 off (the size of YADE's rare
round-off alternative, bench/bench_determinism.py), as if one of its runs had taken it."""

from __future__ import annotations

import numpy as np

from coupling import DemMaterial, DemSettings
from coupling.identity import StateIdentity
from coupling.keys import state_key
from coupling.protocol import CallStats, EvaluateReply, StatesReply
from yade_rev import RevSpec, micro


class _TwoWorkers:
    """Worker w answers P = -(1 + w * offset) (I + dF) for its points; perturbed runs likewise."""

    kind = "fake"
    n_workers = 2

    def __init__(self, offset: float):
        self.offset = offset

    def setup(self, messages):
        self.points = [m.gauss_points for m in messages]

    def evaluate(self, messages):
        replies = []
        for worker, message in enumerate(messages):
            scale = 1.0 + worker * self.offset
            P = -scale * (np.eye(2) + message.increments)
            perturbed = -scale * (np.eye(2) + message.increments[:, None] + message.offsets[None])
            measured = micro.absent(len(message.gauss_points))
            measured["void_ratio"] = 0.2 + worker
            replies.append(EvaluateReply(worker, P, perturbed, None, measured, CallStats()))
        return replies

    def commit(self):
        pass

    def revert(self):
        pass

    def export_states(self):
        return [StatesReply(w, {g: "k" for g in self.points[w]}, {"k": f"worker {w}".encode()}) for w in range(2)]

    def close(self):
        pass


def test_identical_points_get_the_first_points_answer_across_workers():
    spec = RevSpec(n_discs=50)
    F = np.tile(np.eye(2) + np.diag([1e-4, -2e-4]), (4, 1, 1))
    F[3, 0, 0] += 1e-6  # point 3 differs: its own answer
    with DemMaterial(spec, 4, pool=_TwoWorkers(1e-10)) as material:
        P, A = material.evaluate(F)
        # points 0, 2 on worker 0; 1, 3 on worker 1: point 1 is point 0's twin and gets its answer
        assert np.array_equal(P[1], P[0]) and np.array_equal(A[1], A[0])
        assert not np.array_equal(P[3], P[0]) and P[3, 0, 0] != P[2, 0, 0]
        assert np.array_equal(material.trial_micro["void_ratio"][[0, 1, 2]], [0.2, 0.2, 0.2])
        material.commit()
        # The twins keep one history; the point that differed has its own from now on.
        keys = material.identity.keys
        assert keys[0] == keys[1] == keys[2] != keys[3]
        _, states = material.export_states()
        assert states == {"k": b"worker 0"}  # the first worker's copy of a shared state
    # Companion: without dedupe each point keeps its worker's answer, and the twins differ by 1e-10.
    with DemMaterial(spec, 4, DemSettings(dedupe=False), pool=_TwoWorkers(1e-10)) as material:
        P, _ = material.evaluate(F)
        assert not np.array_equal(P[1], P[0])


def test_state_identity_mirrors_the_workers_keys():
    spec = RevSpec(n_discs=50)
    identity = StateIdentity(spec, 3, seeds=[0, 0, 1])
    reference = state_key("reference", spec.key())
    assert identity.keys[0] == identity.keys[1] == reference != identity.keys[2]
    increments = np.zeros((3, 2, 2))
    increments[:, 0, 0] = [-0.0, 0.0, 1e-4]  # -0.0 and 0.0 are one increment (the store adds 0.0)
    snapped, same = identity.snap(increments)
    assert same.tolist() == [0, 0, 2] and np.array_equal(snapped, increments)
    other = identity.keys[2]
    identity.commit(increments)
    # A zero increment commits the state itself (the store's at-rest trial); any other extends the history.
    assert identity.keys[0] == identity.keys[1] == reference
    assert identity.keys[2] == state_key(other, (increments[2] + 0.0).tobytes(), b"")


def test_increments_one_grid_step_apart_are_one_increment():
    """Points of one key whose increments straddle a grid line (one 2^-40 step apart) are twins: they get
    the first one's increment; a point two steps away, or of another key, keeps its own."""
    identity = StateIdentity(RevSpec(n_discs=50), 4, seeds=[0, 0, 0, 1])
    step = 2.0**-40
    increments = np.zeros((4, 2, 2))
    increments[:, 1, 1] = -1e-3 + np.array([0.0, step, 2 * step, 0.0])
    snapped, same = identity.snap(increments, step)
    assert same.tolist() == [0, 0, 2, 3]
    assert np.array_equal(snapped[1], increments[0]) and np.array_equal(snapped[2], increments[2])
    # Without a tolerance only exact equality makes twins.
    assert identity.snap(increments)[1].tolist() == [0, 1, 2, 3]
