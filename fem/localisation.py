"""The width of a localisation band from a strain increment sampled along a line across it.

The rule (docs/theory/second-gradient.md): between two states past the peak the band is where the material
still loads, the points around it unload. Along a line across the band, the band is the run of samples
around the largest increment where the increment is positive; each edge is where the increment crosses
zero, by linear interpolation between the last positive sample and the first one that is not. Its width is
the distance between the two edges. For the one-dimensional second-gradient bar that is the loading zone
of the analytical solution, 2 b = 2 l (pi - atan sqrt(|H| / E)) (docs/theory/second-gradient.md).

Across a band in a plane (:func:`band_across`, what a DEM run's Gauss points give): the field is averaged
over strips parallel to a trial direction, one strip the spacing of the samples wide; the band runs along
the direction whose strip profile peaks highest, and its width is that profile's full width at
``fraction`` of its peak (band_width with the level ``fraction`` x the peak). Half the peak is the
experimentalists' width of a shear band in a digital-image strain map; a threshold above zero is what a
DEM field needs, whose points outside the band still creep a little rather than unload.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy import ndarray

from .errors import SettingsError

__all__ = ["Band", "band_across", "band_width"]


def band_width(position: ndarray, increment: ndarray, level: float = 0.0) -> float:
    """The width of the band where ``increment`` (n,) exceeds ``level`` around its largest value, along the
    line of the samples' ``position`` (n,) (any order; samples at equal positions are averaged). With the
    level 0, the loading zone: where the increment is positive.

    Raises SettingsError when the band reaches an end of the line (no edge there to interpolate) or when
    nothing exceeds the level."""
    position, increment = np.asarray(position, dtype=float), np.asarray(increment, dtype=float)
    if position.shape != increment.shape or position.ndim != 1:
        raise SettingsError(f"position and increment must be two (n,) arrays, got {position.shape}, {increment.shape}")
    x, where = np.unique(position, return_inverse=True)
    d = np.bincount(where, increment) / np.bincount(where) - level
    peak = int(np.argmax(d))
    if not d[peak] > 0:
        raise SettingsError(f"no sample exceeds {level:g}: nothing loads, there is no band")
    left, right = peak, peak
    while left > 0 and d[left - 1] > 0:
        left -= 1
    while right < len(d) - 1 and d[right + 1] > 0:
        right += 1
    if left == 0 or right == len(d) - 1:
        raise SettingsError("the loading zone reaches an end of the line: its width is not measured")
    x_left = x[left - 1] + (x[left] - x[left - 1]) * d[left - 1] / (d[left - 1] - d[left])
    x_right = x[right] + (x[right + 1] - x[right]) * d[right] / (d[right] - d[right + 1])
    return float(x_right - x_left)


@dataclass(frozen=True)
class Band:
    """A band across a plane field: ``width`` (length), ``direction`` (degrees from x, in [0, 180)), and the
    strip profile it was measured on: ``position`` (n_strips,) along the band's normal, ``profile``
    (n_strips,) the strips' mean values."""

    width: float
    direction: float
    position: ndarray
    profile: ndarray


def band_across(
    points: ndarray, values: ndarray, spacing: float, *, fraction: float = 0.5, n_directions: int = 180
) -> Band:
    """The band of a field ``values`` (n,) sampled at ``points`` (n, 2) (module docstring): strips ``spacing``
    wide, trial directions every 180 / ``n_directions`` degrees, the width at ``fraction`` of the peak.

    A strip counts with two samples or more and at least half the median of its direction's strips; the
    peak must lie between two counted strips. Raises SettingsError for bad shapes or settings, and, through
    :func:`band_width`, when the band reaches the field's edge."""
    points, values = np.asarray(points, dtype=float), np.asarray(values, dtype=float)
    n = len(values)
    if points.shape != (n, 2) or values.shape != (n,) or n < 4:
        raise SettingsError(f"points {points.shape} and values {values.shape}: expected (n, 2) and (n,), n >= 4")
    if not (spacing > 0 and 0 < fraction < 1 and n_directions >= 1):
        raise SettingsError(f"spacing {spacing!r} > 0, 0 < fraction {fraction!r} < 1, n_directions "
                            f"{n_directions!r} >= 1 expected")  # fmt: skip
    angle = np.arange(n_directions) * np.pi / n_directions  # of the normal; the band runs at angle + 90
    across = points @ np.stack([np.cos(angle), np.sin(angle)])  # (n, n_directions)
    lowest = across.min(axis=0)
    strip = np.floor((across - lowest) / spacing).astype(int)
    n_strips = int(strip.max()) + 1
    flat = (strip + np.arange(n_directions) * n_strips).ravel()
    size = n_directions * n_strips
    count = np.bincount(flat, minlength=size).reshape(n_directions, n_strips)
    total = np.bincount(flat, np.repeat(values, n_directions), minlength=size).reshape(n_directions, n_strips)
    full = np.nanmedian(np.where(count > 0, count, np.nan), axis=1, keepdims=True)
    kept = count >= np.maximum(2, full / 2)  # a corner's strip of few samples would peak by chance
    mean = np.where(kept, total / np.maximum(count, 1), -np.inf)
    # The peak must have a kept strip on either side: one at an end has no edge there.
    first, last = np.argmax(kept, axis=1), n_strips - 1 - np.argmax(kept[:, ::-1], axis=1)
    inner = (np.arange(n_strips) > first[:, None]) & (np.arange(n_strips) < last[:, None])
    best = int(np.argmax(np.where(inner, mean, -np.inf).max(axis=1)))
    kept = kept[best]
    position = lowest[best] + (np.arange(n_strips)[kept] + 0.5) * spacing
    profile = mean[best, kept]
    width = band_width(position, profile, level=fraction * profile.max())
    return Band(width, float(np.degrees(angle[best]) + 90.0) % 180.0, position, profile)
