"""The width of a band across a plane field (fem.localisation.band_across): planted bands of known width and
direction are found at the resolution of their samples, and bad input is refused with one line."""

from __future__ import annotations

import numpy as np
import pytest

from fem.errors import SettingsError
from fem.localisation import band_across, band_width

SIGMA = 0.1  # the planted band's Gaussian profile: full width at half its peak 2 sqrt(2 ln 2) sigma
FWHM = 2 * np.sqrt(2 * np.log(2)) * SIGMA


def _planted(spacing: float, direction: float, noise: float = 0.05, seed: int = 0):
    """A 1 x 2 specimen sampled on a grid of ``spacing``: a Gaussian band through its centre along
    ``direction`` degrees from x, on noise of standard deviation ``noise``; (points (n, 2), values (n,))."""
    x, y = np.meshgrid(np.arange(spacing / 2, 1, spacing), np.arange(spacing / 2, 2, spacing))
    points = np.column_stack([x.ravel(), y.ravel()])
    angle = np.radians(direction)
    across = (points - [0.5, 1.0]) @ np.array([-np.sin(angle), np.cos(angle)])
    rng = np.random.default_rng(seed)
    return points, np.exp(-(across**2) / (2 * SIGMA**2)) + noise * rng.standard_normal(len(points))


@pytest.mark.parametrize("direction", [45.0, 60.0, 120.0])
def test_a_planted_band_is_measured_closer_the_finer_its_samples(direction):
    errors = []
    for spacing in (1 / 6, 0.125, 0.0625):
        band = band_across(*_planted(spacing, direction), spacing)
        errors.append(abs(band.width / FWHM - 1))
        assert abs((band.direction - direction + 90) % 180 - 90) <= 6, (spacing, band.direction)
    assert errors[-1] < 0.05 and errors[0] < 0.25, errors


def test_the_width_is_at_the_fraction_of_the_peak():
    points, values = _planted(0.05, 60.0, noise=0.0)
    quarter = band_across(points, values, 0.05, fraction=0.25).width
    # A Gaussian's full width at a fraction f of its peak is 2 sigma sqrt(2 ln(1 / f)).
    assert quarter == pytest.approx(2 * SIGMA * np.sqrt(2 * np.log(4)), rel=0.05)


def test_a_band_that_reaches_the_edge_is_not_measured():
    points, _ = _planted(0.1, 60.0)
    with pytest.raises(SettingsError, match="reaches an end"):
        band_across(points, np.ones(len(points)) + points[:, 0] * 1e-3, 0.1)


def test_the_level_of_the_one_dimensional_width():
    x = np.linspace(-1, 1, 201)
    assert band_width(x, 1 - x**2, level=0.75) == pytest.approx(1.0, abs=1e-3)
    assert band_width(x, 1 - x**2 - 0.1) == pytest.approx(2 * np.sqrt(0.9), abs=1e-3)


@pytest.mark.parametrize(
    "points, values, spacing, match",
    [
        (np.zeros((5, 3)), np.zeros(5), 0.1, "expected \\(n, 2\\)"),
        (np.zeros((5, 2)), np.zeros(4), 0.1, "expected \\(n, 2\\)"),
        (np.random.default_rng(0).random((9, 2)), np.zeros(9), 0.0, "spacing"),
    ],
)
def test_bad_input_is_one_line(points, values, spacing, match):
    with pytest.raises(SettingsError, match=match):
        band_across(points, values, spacing)
