"""The width of a localisation band from a strain increment sampled along a line across it.

The rule (docs/theory/second-gradient.md): between two states past the peak the band is where the material
still loads, the points around it unload. Along a line across the band, the band is the run of samples
around the largest increment where the increment is positive; each edge is where the increment crosses
zero, by linear interpolation between the last positive sample and the first one that is not. Its width is
the distance between the two edges. For the one-dimensional second-gradient bar that is the loading zone
of the analytical solution, 2 b = 2 l (pi - atan sqrt(|H| / E)) (docs/theory/second-gradient.md).
"""

from __future__ import annotations

import numpy as np
from numpy import ndarray

from .errors import SettingsError

__all__ = ["band_width"]


def band_width(position: ndarray, increment: ndarray) -> float:
    """The width of the band of positive ``increment`` (n,) around its largest value, along the line of the
    samples' ``position`` (n,) (any order; samples at equal positions are averaged).

    Raises SettingsError when the band reaches an end of the line (no edge there to interpolate) or when
    nothing loads (no positive increment)."""
    position, increment = np.asarray(position, dtype=float), np.asarray(increment, dtype=float)
    if position.shape != increment.shape or position.ndim != 1:
        raise SettingsError(f"position and increment must be two (n,) arrays, got {position.shape}, {increment.shape}")
    x, where = np.unique(position, return_inverse=True)
    d = np.bincount(where, increment) / np.bincount(where)
    peak = int(np.argmax(d))
    if not d[peak] > 0:
        raise SettingsError("no sample has a positive increment: nothing loads, there is no band")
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
