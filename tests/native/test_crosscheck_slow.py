"""The 400-disc cross-check along the drained biaxial path to 2 % axial strain (slow: 6-10 minutes here).

Stated tolerance: up to YADE's peak of q/p, every record's stress within 3 % (max entry difference over
max |sigma|), and the peak q/p within 5 %. After the peak the two engines follow different rearrangements
of the same sample (YADE alone differs by up to 0.25 in q/p between loading rates, YADE-NOTES): the
difference there is reported (in the table the run writes), not bounded.

Measured (2026-12-16): 0.84 % up to the peak at eps_a = 0.008, peak q/p 0.917 (YADE) and 0.921 (native);
after the peak 0.2-5.5 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from cases.crosscheck import compare

PRE_PEAK = 0.03
PEAK = 0.05


def q_over_p(cauchy: np.ndarray) -> np.ndarray:
    p = -0.5 * np.trace(cauchy, axis1=1, axis2=2)
    q = np.sqrt((cauchy[:, 0, 0] - cauchy[:, 1, 1]) ** 2 + 4 * cauchy[:, 0, 1] ** 2)
    return q / p


@pytest.mark.slow
def test_drained_400_discs_to_two_percent(tmp_path, cache_dir):
    s = compare("biaxial", n_discs=400, strain=0.02, n_records=20, out=tmp_path, cache_dir=cache_dir)
    yade, native = s["tracks"]
    ratio_y, ratio_n = q_over_p(yade.cauchy), q_over_p(native.cauchy)
    peak = int(np.argmax(ratio_y))
    print((tmp_path / "crosscheck-biaxial.md").read_text())
    print(f"peak q/p: YADE {ratio_y[peak]:.3f} at {yade.eps[peak]:.3f}, native {ratio_n.max():.3f}")
    assert np.max(s["rel_stress"][: peak + 1]) < PRE_PEAK
    assert abs(ratio_n.max() - ratio_y[peak]) < PEAK * ratio_y[peak]
