"""The closed forms beside the footing and retaining-wall results, against textbook values."""

from __future__ import annotations

import math

import pytest

from cases.errors import CaseError
from cases.references import bearing_capacity_factor, friction_angle, passive_coefficient


def test_textbook_values():
    phi = math.radians(30.0)
    assert passive_coefficient(phi) == pytest.approx(3.0, rel=1e-12)
    assert bearing_capacity_factor(phi) == pytest.approx(18.401, rel=1e-4)  # Prandtl's N_q at 30 degrees
    assert bearing_capacity_factor(0.0) == pytest.approx(1.0)  # no friction: the surcharge alone
    # sin(phi) = (s1 - s2) / (s1 + s2) = (q / p') / 2: s1 = 3 s2 is 30 degrees and q/p' = 1.
    assert math.degrees(friction_angle(1.0)) == pytest.approx(30.0, rel=1e-12)


@pytest.mark.parametrize("ratio", [-0.1, 2.0, math.nan])
def test_a_stress_ratio_outside_the_2d_range_is_refused(ratio):
    with pytest.raises(CaseError, match="q/p'"):
        friction_angle(ratio)


def test_an_angle_outside_its_range_is_refused():
    with pytest.raises(CaseError, match="expected 0 <= phi < pi/2"):
        passive_coefficient(math.pi / 2)
