"""Perturbation size delta for the finite-difference DEM tangent: noise against curvature.

For a REV at its reference state under an axial increment dF, prints:
- the stress noise: the scatter of P(dF + s e_yy) about a straight line over tiny s (what a
  perturbation must dwarf), relative to sigma0;
- for each delta, the forward and central tangents' components A_xxxx, A_yyyy, A_xxyy and the
  difference between forward and central (curvature plus noise), relative to the largest modulus.
The default delta (coupling.tangent.DEFAULT_DELTA) should sit where that difference is smallest.

    PYTHONPATH=. /usr/bin/python3 bench/bench_tangent.py [--discs 400] [--strain 1e-4]
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from coupling import DEFAULT_DELTA, DemMaterial, DemSettings
from yade_rev import RevSpec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--discs", type=int, default=400)
    parser.add_argument("--strain", type=float, default=1e-4)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    spec = RevSpec(n_discs=args.discs)
    sigma0 = spec.sigma0
    dF = np.array([[0.0, 0.0], [0.0, -args.strain]])
    F = (np.eye(2) + dF)[None]
    print(f"{args.discs} discs, increment eps_yy = -{args.strain:g}, default delta = {DEFAULT_DELTA:g}")
    with DemMaterial(spec, 1, DemSettings(tangent="forward"), pool="inprocess") as material:
        offsets = np.linspace(-1e-7, 1e-7, 9)
        stresses = []
        for s in offsets:
            P, _ = material.evaluate(F + np.array([[0.0, 0.0], [0.0, s]])[None], tangent=False)
            stresses.append(P[0])
        stresses = np.array(stresses)
        noise = 0.0
        for i, j in [(0, 0), (1, 1), (0, 1)]:
            fit = np.polyfit(offsets, stresses[:, i, j], 1)
            noise = max(noise, float(np.std(stresses[:, i, j] - np.polyval(fit, offsets))))
        print(f"stress noise over |s| <= 1e-7: {noise / sigma0:.2e} sigma0")
    print(f"\n{'delta':>8} {'A_xxxx':>9} {'A_yyyy':>9} {'A_xxyy':>9} {'A_yyxx':>9}  |forward - central| / max|A|")
    for delta in (1e-7, 1e-6, 1e-5, 1e-4, 1e-3):
        tangents = {}
        for strategy in ("forward", "central"):
            with DemMaterial(spec, 1, DemSettings(tangent=strategy, delta=delta), pool="inprocess") as material:
                _, A = material.evaluate(F)
            tangents[strategy] = A[0]
        A = tangents["forward"]
        scale = np.abs(tangents["central"]).max()
        difference = np.abs(A - tangents["central"]).max() / scale
        print(
            f"{delta:8.0e} {A[0, 0, 0, 0] / sigma0:9.1f} {A[1, 1, 1, 1] / sigma0:9.1f} {A[0, 0, 1, 1] / sigma0:9.1f} "
            f"{A[1, 1, 0, 0] / sigma0:9.1f}  {difference:.2e}"
        )
    print("(moduli in units of sigma0)")


if __name__ == "__main__":
    main()
