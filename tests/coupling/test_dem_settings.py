"""coupling.DemSettings: the DEM material's numerical settings, frozen, each bad value refused when made with
one line naming it and what is expected (no REV is built)."""

from __future__ import annotations

import dataclasses

import pytest

from coupling import DEFAULT_DELTA, DemMaterial, DemSettings
from coupling.errors import CouplingSettingsError
from coupling.selective import SelectiveSettings


def test_the_settings_are_frozen_and_default_to_the_papers_forward_tangent():
    settings = DemSettings()
    assert (settings.tangent, settings.delta, settings.perturbation) == ("forward", None, DEFAULT_DELTA)
    assert settings.dedupe and not settings.drift_floor and settings.increment_quantum == 2.0**-40
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.tangent = "secant"
    assert dataclasses.replace(settings, delta=1e-6).perturbation == 1e-6


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({"tangent": "broyden"}, "unknown tangent strategy 'broyden', expected one of forward"),
        ({"delta": 0.0}, "delta must be a positive finite number, got 0.0"),
        ({"delta": "1e-4"}, "delta must be a positive finite number, got '1e-4'"),
        ({"dedupe": 1}, "dedupe must be True or False, got 1"),
        ({"increment_quantum": 1e-12}, "increment_quantum must be a power of two between 2^-60 and 2^-20, got 1e-12"),
        ({"max_increment": float("inf")}, "max_increment must be a positive finite number, got inf"),
        ({"rest_tangent": "plastic"}, "rest_tangent must be 'elastic' or 'strategy', got 'plastic'"),
        ({"drift_floor": "yes"}, "drift_floor must be True or False, got 'yes'"),
        ({"settle_drift": float("nan")}, "settle_drift must be finite and >= 0, got nan"),
        ({"settle_windows": True}, "settle_windows must be an int >= 1, got True"),
        ({"step_chord": True}, "step_chord updates the held secant tangent: expected tangent 'secant', got 'forward'"),
        ({"selective": {"enabled": True}}, "selective must be a coupling.selective.SelectiveSettings or None"),
    ],
)
def test_a_bad_value_is_refused_with_its_name_and_what_is_expected(bad, message):
    with pytest.raises(CouplingSettingsError) as refused:
        DemSettings(**bad)
    text = str(refused.value)
    assert text.startswith(message) and "\n" not in text


def test_the_values_a_case_gives_are_accepted():
    settings = DemSettings(
        tangent="secant", delta=1e-4, max_increment=0.02, drift_floor=True, settle_drift=1e-3, settle_windows=10,
        step_chord=True, selective=SelectiveSettings(enabled=True),
    )  # fmt: skip
    assert settings.step_chord and settings.selective.enabled


def test_the_material_refuses_anything_but_settings_before_starting_a_worker():
    with pytest.raises(CouplingSettingsError, match=r"settings must be a coupling\.DemSettings or None, got"):
        DemMaterial(None, 1, {"tangent": "secant"}, pool="inprocess")
