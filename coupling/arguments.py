"""DemMaterial's arguments, validated: each bad value refused with what is expected (CouplingSettingsError)."""

from __future__ import annotations

import numpy as np

from coupling.errors import CouplingSettingsError


def check_settings(
    n_gauss_points, delta: float, increment_quantum: float | None, max_increment: float, rest_tangent: str,
    settle_drift: float, settle_windows: int, strategy: str, step_chord: bool,
) -> None:  # fmt: skip
    """DemMaterial's numeric settings, each refused with the value and what is expected."""
    if not isinstance(n_gauss_points, int | np.integer) or n_gauss_points < 1:
        raise CouplingSettingsError(f"n_gauss_points must be a positive int, got {n_gauss_points!r}")
    if not np.isfinite(delta) or delta <= 0:
        raise CouplingSettingsError(f"delta must be a positive finite number, got {delta!r}")
    if increment_quantum is not None:
        exponent = np.log2(increment_quantum) if increment_quantum > 0 else np.nan
        if not (np.isfinite(exponent) and exponent == round(exponent) and -60 <= exponent <= -20):
            raise CouplingSettingsError(
                f"increment_quantum must be a power of two between 2^-60 and 2^-20, got {increment_quantum!r}"
            )
    if not (np.isfinite(max_increment) and max_increment > 0):
        raise CouplingSettingsError(f"max_increment must be a positive finite number, got {max_increment!r}")
    if rest_tangent not in ("elastic", "strategy"):
        raise CouplingSettingsError(f"rest_tangent must be 'elastic' or 'strategy', got {rest_tangent!r}")
    if not (np.isfinite(settle_drift) and settle_drift >= 0):
        raise CouplingSettingsError(f"settle_drift must be finite and >= 0, got {settle_drift!r}")
    if not isinstance(settle_windows, int | np.integer) or isinstance(settle_windows, bool) or settle_windows < 1:
        raise CouplingSettingsError(f"settle_windows must be an int >= 1, got {settle_windows!r}")
    if not isinstance(step_chord, bool | np.bool_):
        raise CouplingSettingsError(f"step_chord must be True or False, got {step_chord!r}")
    if step_chord and strategy != "secant":
        raise CouplingSettingsError(
            f"step_chord updates the held secant tangent: expected tangent 'secant', got {strategy!r}"
        )


def checked_seeds(seeds, n_gauss_points: int) -> list[int] | None:
    """One int seed per Gauss point, or None (all points start from the spec's sample)."""
    if seeds is None:
        return None
    seeds = [int(s) for s in np.asarray(seeds).ravel()]
    if len(seeds) != n_gauss_points:
        raise CouplingSettingsError(f"{len(seeds)} seeds given for {n_gauss_points} Gauss points")
    return seeds
