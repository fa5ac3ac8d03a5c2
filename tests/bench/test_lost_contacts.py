"""bench/diagnosis/lost_contacts.py's mode count: the localising case's coarse mesh has no zero-energy mode
with a few points of the band without stiffness, and has some when a whole element has none."""

from __future__ import annotations

from bench.diagnosis.lost_contacts import zero_modes
from cases.config import load_case


def test_dead_points_make_no_mechanism_of_the_coarse_mesh_but_a_dead_element_does():
    case = load_case("biaxial-drained-localising", preset="coarse")
    assert zero_modes(case, []) == (0, 54)
    assert zero_modes(case, [17, 22, 11]) == (0, 54)  # the points of the stopped run (section 15)
    n_zero, _ = zero_modes(case, [16, 17, 18, 19])  # every point of element 4
    assert n_zero > 0
