"""DemMaterial's Gauss-point count and seeds, validated: each bad value refused with what is expected."""

from __future__ import annotations

import numpy as np

from coupling.errors import CouplingSettingsError


def check_n_gauss_points(n_gauss_points) -> int:
    """The number of Gauss points as an int, refused unless it is a positive int (the numerical settings are
    checked by coupling.settings.DemSettings)."""
    if not isinstance(n_gauss_points, int | np.integer) or n_gauss_points < 1:
        raise CouplingSettingsError(f"n_gauss_points must be a positive int, got {n_gauss_points!r}")
    return int(n_gauss_points)


def checked_seeds(seeds, n_gauss_points: int) -> list[int] | None:
    """One int seed per Gauss point, or None (all points start from the spec's sample)."""
    if seeds is None:
        return None
    seeds = [int(s) for s in np.asarray(seeds).ravel()]
    if len(seeds) != n_gauss_points:
        raise CouplingSettingsError(f"{len(seeds)} seeds given for {n_gauss_points} Gauss points")
    return seeds
