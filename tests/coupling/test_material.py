"""DemMaterial against the REV driven directly: stress, tangent, commit/revert, dedupe, pools."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from coupling import DemMaterial, DemSettings, InProcessPool
from coupling.errors import CouplingSettingsError, ProtocolError
from coupling.protocol import Evaluate
from coupling.store import GaussPointStore
from fem.errors import MaterialFailure
from tests.coupling.reproduce import assert_reproduced
from tests.coupling.tolerances import CHECK_TANGENT, FORWARD_VS_CENTRAL, RELAXATION_DRIFT


def _material(spec, cache, settings=None, n_gp=1, **options):
    """A DemMaterial of ``n_gp`` points with ``settings`` (a DemSettings; None: its defaults), in process
    unless ``options`` name another pool."""
    options.setdefault("pool", "inprocess")
    return DemMaterial(spec, n_gp, settings, cache_dir=cache, **options)


def test_stress_equals_the_rev_driven_directly(small_spec, rev_cache, compression):
    from yade_rev import Rev

    rev = Rev(small_spec, cache_dir=rev_cache)
    direct, _ = rev.advance(rev.reference, compression, keep_state=False)
    with _material(small_spec, rev_cache) as material:
        P, A = material.evaluate((np.eye(2) + compression)[None])
    assert_reproduced("DemMaterial vs the REV driven directly", P[0], direct.P)
    assert A.shape == (1, 2, 2, 2, 2) and np.all(np.isfinite(A))


def test_forward_tangent_agrees_with_central_differences(small_spec, rev_cache, compression):
    F = (np.eye(2) + compression)[None]
    # At delta = 1e-6 forward and central differences differ by the curvature of the response
    # over delta and by the DEM stress noise (tests/coupling/tolerances.py).
    with _material(small_spec, rev_cache, DemSettings(tangent="forward", delta=1e-6)) as forward:
        _, A_forward = forward.evaluate(F)
    with _material(small_spec, rev_cache, DemSettings(tangent="central", delta=1e-6)) as central:
        _, A_central = central.evaluate(F)
    scale = np.abs(A_central).max()
    assert np.abs(A_forward - A_central).max() < FORWARD_VS_CENTRAL * scale
    # The tangent of a confined granular sample: positive normal moduli, order kappa * sigma0 / 10.
    moduli = np.array([A_forward[0, 0, 0, 0, 0], A_forward[0, 1, 1, 1, 1]])
    assert np.all(moduli > 10 * small_spec.sigma0) and np.all(moduli < small_spec.kappa * small_spec.sigma0)


def test_tangent_matches_fem_check_tangent(small_spec, rev_cache, compression):
    from fem.tangent_check import check_tangent

    with _material(small_spec, rev_cache, DemSettings(tangent="central", delta=1e-6)) as material:
        report = check_tangent(material, (np.eye(2) + compression)[None], step=1.0e-6)
    assert report.max_relative_error < CHECK_TANGENT, report


def test_revert_then_reevaluate_is_bitwise_and_commit_moves_on(small_spec, rev_cache, compression):
    F = (np.eye(2) + compression)[None]
    with _material(small_spec, rev_cache) as material:
        P1, A1 = material.evaluate(F)
        material.revert()
        P2, A2 = material.evaluate(F)
        assert_reproduced("P after revert", P1, P2)
        assert_reproduced("A after revert", A1, A2)
        material.commit()
        assert np.array_equal(material.committed_F, F)
        # From the committed state a zero increment only relaxes: the stress barely moves.
        P3, _ = material.evaluate(F, tangent=False)
        assert np.abs(P3 - P1).max() < RELAXATION_DRIFT * small_spec.sigma0
        # Twice the increment from the reference differs from the committed path's first step.
        P4, _ = material.evaluate(F + compression[None], tangent=False)
        assert not np.array_equal(P4, P1)


def test_dedupe_runs_each_distinct_increment_once(small_spec, rev_cache, compression):
    F = np.tile(np.eye(2) + compression, (4, 1, 1))
    results = {}
    for dedupe in (True, False):
        with _material(small_spec, rev_cache, DemSettings(dedupe=dedupe), n_gp=4) as material:
            P, A = material.evaluate(F)
            material.commit()
            P2, A2 = material.evaluate(F + compression[None])
            results[dedupe] = (P, A, P2, A2, material.stats.total.runs, material.stats.total.saved_runs)
    on, off = results[True], results[False]
    for name, a, b in zip(("P", "A", "P2", "A2"), on[:4], off[:4], strict=True):
        assert_reproduced(f"{name} with and without dedupe", a, b)
    assert on[4] * 4 == off[4] == 2 * 4 * 5, f"REV runs with dedupe {on[4]}, without {off[4]}"
    assert on[5] == 3 * 2 * 5


def test_modified_newton_runs_perturbations_once_per_step(small_spec, rev_cache, compression):
    F = (np.eye(2) + compression)[None]
    with _material(small_spec, rev_cache, DemSettings(tangent="modified")) as material:
        _, A1 = material.evaluate(F)
        runs = material.stats.total.runs
        _, A2 = material.evaluate(F + 0.5 * compression[None])
        assert material.stats.total.runs == runs + 1, "later iterations reuse the step's tangent"
        assert A2 is A1
        material.commit()
        material.evaluate(F + compression[None])
        assert material.stats.total.runs == runs + 1 + 5


def test_lagged_tangent_serves_the_next_steps_and_the_predictor(small_spec, rev_cache, compression):
    """'lagged': the forward tangent of one step is reused (no perturbation run), at rest too, through
    LAGGED_STEPS steps; then measured again; a revert (step cut) drops it."""
    from coupling.tangent import LAGGED_STEPS

    F = (np.eye(2) + compression)[None]
    with _material(small_spec, rev_cache, DemSettings(tangent="lagged")) as material:
        _, measured = material.evaluate(F)
        runs = material.stats.total.runs
        assert runs == 5
        for step in range(1, LAGGED_STEPS):
            material.commit()
            _, at_rest = material.evaluate(material.committed_F)  # the tangent predictor's call: no run
            assert at_rest is measured and material.stats.total.runs == runs, step
            F = F + compression[None]
            _, A = material.evaluate(F)
            runs += 1
            assert A is measured and material.stats.total.runs == runs, step
        material.commit()
        _, fresh = material.evaluate(F + compression[None])
        assert fresh is not measured and material.stats.total.runs == runs + 5
        material.revert()
        _, again = material.evaluate(F + compression[None])
        assert again is not fresh  # measured anew after the cut (its runs are the trial cache's)


def test_secant_tangent_is_measured_once_then_updated_by_every_evaluation(small_spec, rev_cache, compression):
    """'secant': a forward tangent at the first non-rest tangent (5 runs), then Broyden's update from each
    evaluation (1 run each, stress-only ones too) so that A : (dF' - dF) = P' - P; it serves the next step's
    predictor at rest; forget_tangent (fem's predictor) or a revert (step cut) drops it and the next tangent is
    measured again."""
    F = (np.eye(2) + compression)[None]
    with _material(small_spec, rev_cache, DemSettings(tangent="secant")) as material:
        _, measured = material.evaluate(F)
        assert material.stats.total.runs == 5
        P2, _ = material.evaluate(F + 0.5 * compression[None], tangent=False)
        P3, updated = material.evaluate(F + 0.75 * compression[None])
        assert material.stats.total.runs == 7
        secant = np.einsum("giJkL,gkL->giJ", updated, 0.25 * compression[None])
        assert np.allclose(secant, P3 - P2, rtol=0, atol=1e-9 * np.abs(P3).max())
        assert not np.allclose(np.einsum("giJkL,gkL->giJ", measured, 0.25 * compression[None]), P3 - P2)
        assert not material.holds_earlier_tangent()  # measured in this step (fem retries no attempt on it)
        material.commit()
        assert material.holds_earlier_tangent()
        _, at_rest = material.evaluate(material.committed_F)  # the tangent predictor's call: no run, no update
        assert np.array_equal(at_rest, updated) and material.stats.total.runs == 7
        # fem's predictor may drop the held tangent (forget_tangent); at rest the fresh one is the affine
        # stiffness, and the next non-rest tangent is measured again.
        assert material.forget_tangent() and not material.forget_tangent()
        assert not material.holds_earlier_tangent()
        _, fresh = material.evaluate(material.committed_F)
        assert not np.array_equal(fresh, updated) and material.stats.total.runs == 7
        material.evaluate(material.committed_F + compression[None])
        assert material.stats.total.runs == 7 + 5
        material.revert()
        material.evaluate(material.committed_F + compression[None])
        assert material.stats.total.runs == 7 + 5 + 5


def test_one_and_two_workers_are_bitwise_identical(small_spec, rev_cache, compression):
    # Bitwise, except YADE's rare round-off alternative (about 1 run in 1000: tests/coupling/reproduce.py).
    rng = np.random.default_rng(5)
    F = np.eye(2) + compression + rng.uniform(-3e-5, 3e-5, size=(4, 2, 2))
    outputs = []
    for workers in (1, 2):
        with DemMaterial(small_spec, 4, pool="process", workers=workers, cache_dir=rev_cache) as material:
            P, A = material.evaluate(F)
            material.commit()
            P2, A2 = material.evaluate(F + compression[None])
            split = [w.runs for w in material.stats.per_worker]
            outputs.append((P, A, P2, A2, split))
    for name, a, b in zip(("P", "A", "P2", "A2"), outputs[0][:4], outputs[1][:4], strict=True):
        for g in range(4):
            assert_reproduced(f"{name} at Gauss point {g}, 1 vs 2 workers", a[g], b[g])
    assert outputs[0][4] == [40] and outputs[1][4] == [20, 20], outputs[1][4]


def test_in_process_and_worker_processes_agree_bitwise(small_spec, rev_cache, compression):
    F = (np.eye(2) + compression)[None]
    with (
        _material(small_spec, rev_cache) as local,
        _material(small_spec, rev_cache, pool="process", workers=1) as remote,
    ):
        for name, a, b in zip("PA", local.evaluate(F), remote.evaluate(F), strict=True):
            assert_reproduced(f"{name} in-process vs worker process", a, b)


def test_messages_are_small_and_versioned(small_spec, rev_cache, compression):
    message = Evaluate(gauss_points=tuple(range(16)), increments=np.zeros((16, 2, 2)), offsets=np.zeros((4, 2, 2)))
    assert len(pickle.dumps(message)) < 2000
    store = GaussPointStore()
    with pytest.raises(ProtocolError, match="protocol version 0, expected 1"):
        store.evaluate(
            Evaluate(gauss_points=(0,), increments=np.zeros((1, 2, 2)), offsets=np.zeros((0, 2, 2)), version=0)
        )


def test_bad_input_is_refused(small_spec, rev_cache):
    with pytest.raises(CouplingSettingsError, match="unknown tangent strategy 'broyden'"):
        DemSettings(tangent="broyden")
    with pytest.raises(CouplingSettingsError, match="delta must be a positive"):
        DemSettings(delta=-1.0)
    with pytest.raises(ValueError, match="3 seeds given for 4 Gauss points"):
        _material(small_spec, rev_cache, n_gp=4, seeds=[1, 2, 3])
    with (
        _material(small_spec, rev_cache) as material,
        pytest.raises(ValueError, match=r"expected \(1, 2, 2\)"),
    ):
        material.evaluate(np.eye(2))
    with _material(small_spec, rev_cache) as material, pytest.raises(MaterialFailure, match="max_increment"):
        material.evaluate((np.eye(2) + np.array([[0.0, 0.0], [0.0, -0.2]]))[None])
    assert material.stats.total.runs == 0, "a diverging iterate must cost no REV run"


def test_states_export_and_resume_bitwise(small_spec, rev_cache, compression):
    F = np.tile(np.eye(2) + compression, (2, 1, 1))
    with _material(small_spec, rev_cache, n_gp=2) as material:
        material.evaluate(F)
        material.commit()
        keys, states = material.export_states()
        assert len(states) == 1, "two identical points share one committed state"
        P_next, A_next = material.evaluate(F + compression[None])
    with DemMaterial(
        small_spec, 2, pool=InProcessPool(1), cache_dir=rev_cache, states=(keys, states), committed_F=F
    ) as resumed:
        P_resumed, A_resumed = resumed.evaluate(F + compression[None])
    assert_reproduced("P after resuming", P_next, P_resumed)
    assert_reproduced("A after resuming", A_next, A_resumed)


def test_elastic_tangent_is_the_affine_upper_bound(small_spec, rev_cache, compression):
    F = (np.eye(2) + compression)[None]
    with _material(small_spec, rev_cache, DemSettings(tangent="elastic")) as elastic:
        _, A_elastic = elastic.evaluate(F)
        assert elastic.stats.total.runs == 1, "the elastic tangent needs no extra REV run"
    with _material(small_spec, rev_cache, DemSettings(tangent="forward")) as forward:
        _, A_forward = forward.evaluate(F)
    assert A_elastic.shape == (1, 2, 2, 2, 2) and np.all(np.isfinite(A_elastic))
    # No rearrangement: stiffer than the relaxed response in the normal directions.
    for index in [(0, 0, 0, 0, 0), (0, 1, 1, 1, 1)]:
        assert A_elastic[index] > A_forward[index] > 0


def test_at_rest_tangent_is_the_affine_stiffness_and_runs_no_perturbation(small_spec, rev_cache, compression):
    # fem's tangent predictor evaluates the committed state itself (a zero increment): the forward
    # strategy must then take the affine stiffness of that state, with no run at all: the stress is
    # the committed one, bitwise, and so is the void ratio.
    from coupling.tangent import from_affine_stiffness
    from yade_rev import Rev, RevState

    F = (np.eye(2) + compression)[None]
    with _material(small_spec, rev_cache, DemSettings(tangent="forward")) as material:
        P_committed, _ = material.evaluate(F, tangent=False)
        material.commit()
        keys, states = material.export_states()
        runs = material.stats.total.runs
        P, A = material.evaluate(F)
        assert material.stats.total.runs == runs, "the at-rest state runs neither a zero increment nor a perturbation"
        assert np.array_equal(P, P_committed) and np.array_equal(
            material.trial_micro["void_ratio"], material.void_ratio
        )
    rev = Rev(small_spec, cache_dir=rev_cache)
    rev.restore(RevState.from_bytes(states[keys[0]]))
    assert np.array_equal(A, from_affine_stiffness(F, rev.affine_stiffness()[None]))


def test_round_off_differences_share_runs(small_spec, rev_cache, compression):
    F = np.tile(np.eye(2) + compression, (4, 1, 1))
    F[1:] += np.array([1e-17, -2e-17, 3e-17])[:, None, None]  # what different shape-function paths give
    with _material(small_spec, rev_cache, n_gp=4) as material:
        P, _ = material.evaluate(F)
    assert material.stats.total.runs == 5 and material.stats.total.saved_runs == 15
    assert all(np.array_equal(P[0], P[g]) for g in range(4))


def test_per_point_seeds_give_a_heterogeneous_field(small_spec, rev_cache, compression):
    F = np.tile(np.eye(2) + compression, (3, 1, 1))
    seeds = [small_spec.seed, small_spec.seed, small_spec.seed + 1]
    with _material(small_spec, rev_cache, n_gp=3, seeds=seeds) as material:
        P, _ = material.evaluate(F, tangent=False)
        keys, states = material.export_states()
    assert np.array_equal(P[0], P[1]) and not np.array_equal(P[0], P[2])
    assert len(states) == 2 and keys[0] == keys[1] != keys[2]


def test_drift_floor_reports_the_committed_states_drift_over_min_steps(small_spec, rev_cache, compression):
    """Without relaxation, drift_floor makes each trial's stress noise |P(min_steps at dF = 0) - P_committed|
    of its committed state: bitwise the REV driven directly, one run more per
    committed state; without drift_floor the noise of a protocol that does not relax is 0."""
    import dataclasses

    from yade_rev import Rev

    spec = dataclasses.replace(small_spec, quasi_static=small_spec.quasi_static.loading_only())
    rev = Rev(spec, cache_dir=rev_cache)
    _, first = rev.advance(rev.reference, compression)
    n_steps = spec.quasi_static.n_steps(np.eye(2))
    drifted, _ = rev.advance(first, np.zeros((2, 2)), keep_state=False, n_steps=n_steps)
    expected = np.abs(drifted.P - first.P)
    F1 = (np.eye(2) + compression)[None]
    counts, noises, answers = {}, {}, {}
    for drift_floor in (True, False):
        # The elastic tangent reads the trial's own scene: the drift run must not have replaced it.
        with _material(spec, rev_cache, DemSettings(tangent="elastic", drift_floor=drift_floor)) as material:
            material.evaluate(F1, tangent=False)
            material.commit()
            answers[drift_floor] = material.evaluate(F1 + compression)
            noises[drift_floor] = material.stress_noise()[0]
            counts[drift_floor] = material.stats.total.runs
    assert np.array_equal(noises[True], expected) and expected.max() > 0
    assert not np.any(noises[False])
    assert counts[True] == counts[False] + 2  # the reference's drift, then the committed state's
    for with_drift, without in zip(answers[True], answers[False], strict=True):  # P and A
        assert np.array_equal(with_drift, without)


@pytest.mark.parametrize("tangent", ["forward", "secant"])
def test_live_scenes_change_no_bit_of_the_results(small_spec, rev_cache, compression, tangent):
    """Runs from states still live in a scene (yade_rev.live) give the bits of runs from restored states."""
    from yade_rev import live

    F = np.eye(2) + np.stack([compression, 0.5 * compression])
    outputs, reused = [], []
    try:
        for capacity in (0, 16):
            scenes = live.set_capacity(capacity)
            with _material(small_spec, rev_cache, DemSettings(tangent=tangent), n_gp=2) as material:
                results = []
                for step in (1, 2):
                    for iteration in (1.0, 1.1):
                        results += material.evaluate(F + (step - 1 + iteration) * compression)
                    material.commit()
            outputs.append(results)
            reused.append(scenes.reused)
    finally:
        live.set_capacity(live.capacity_from_env())
    assert reused[0] == 0 and reused[1] > 0, reused
    for k, (a, b) in enumerate(zip(*outputs, strict=True)):
        assert np.array_equal(a, b), f"output {k}: apart by {np.abs(a - b).max() / np.abs(a).max():.1e}"
