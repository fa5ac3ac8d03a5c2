"""bench/bench_selective.py compare: the platen force curve lines up with the load factors it is read at."""

from __future__ import annotations

import numpy as np

from bench import bench_selective


class _Run:
    """A run file's history as compare reads it: one row per record, the reference (record 0) first."""

    def column(self, name):
        assert name == "load_factor"
        return np.array([0.0, 0.25, 0.5, 1.0])

    def forces(self, name):
        assert name == "footing"
        return np.array([[np.nan, np.nan], [0.0, -1.0], [0.0, -2.0], [0.0, -4.0]])


def test_the_force_curve_has_one_force_per_load_factor_from_record_one_on():
    lam, force = bench_selective._force_curve(_Run(), "footing")
    np.testing.assert_array_equal(lam, [0.25, 0.5, 1.0])
    np.testing.assert_array_equal(force, [1.0, 2.0, 4.0])
