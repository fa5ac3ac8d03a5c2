"""Tolerances of the coupling tests, each with the reason for its size.

A tolerance here is the largest difference a correct implementation can show; a logic error (an index
order, a wrong state, a lost commit) shows as 1e-3 of the scale or more, far beyond each of them.
"""

from __future__ import annotations

#: Finite-difference tangents of an exactly linear P(F) = C : F, relative to max |C|. Only cancellation
#: in P(F + delta e) - P(F) remains: about |C| |F| eps / delta = 4 x 2.2e-16 / 1e-4, some 1e-11.
LINEAR_DIFFERENCE = 1e-9

#: Central difference (step AFFINE_STEP) of P = J sigma F^-T against the closed-form affine tangent,
#: relative to its largest entry: truncation h^2 |d3P| ~ 1e-10 plus cancellation eps / h ~ 2e-11.
AFFINE_DIFFERENCE = 1e-7
AFFINE_STEP = 1e-5

#: Largest difference, relative to the array's largest entry, accepted as YADE's round-off alternative
#: (about one REV run in 1000 takes a trajectory 1e-10 apart, amplified by 1/delta and Newton to ~1e-7:
#: tests/coupling/reproduce.py).
ROUNDOFF = 1e-6

#: Forward against central tangent of a REV at delta = 1e-6, relative to the largest modulus: measured
#: 0.07-0.11 % on 100 and 400 discs (coupling/README.md); 20x that for the 64-disc test sample's noise.
FORWARD_VS_CENTRAL = 0.02

#: fem.check_tangent's central differences (step 1e-6) against the REV's central tangent: the same
#: sources as FORWARD_VS_CENTRAL (DEM noise over the step, sliding within it).
CHECK_TANGENT = 0.02

#: Stress drift of a zero increment from a committed state, in units of sigma0: the relaxation of the
#: committed state only (unbalanced force below the REV's tolerance), measured ~1e-4.
RELAXATION_DRIFT = 1e-2

#: Mean sigma_xx of a one-element drained step against the lateral pressure it carries, relative: the
#: force balance holds to Newton's relative residual (1e-3 in test_run.py), not exactly.
LATERAL_PRESSURE = 1e-2
