"""Tolerances of the coupling tests, each with the reason for its size, and the bounds on REV-run counts.

A tolerance here is the largest difference a correct implementation can show; a logic error (an index
order, a wrong state, a lost commit) shows as 1e-3 of the scale or more, far beyond each of them.

A count of REV runs is bitwise reproducible on one machine but not from one machine to another (YADE's
round-off alternatives take the 64-disc sample on another trajectory), so each bound below is the measured
count with room for that spread, and a comparison of two settings is asserted as a ratio measured in the
same session, not as two counts.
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

# ---- REV runs of tests/coupling/test_stability.py (one Q8 element, 4 Gauss points, 64 discs) ----------------

#: The rough-platen element to 2 % with the shipped settings: measured 260 runs (one machine); twice that
#: for the spread between machines. The settings of before paid 1340-1604 for the same run.
ROUGH_RUNS = 500

#: The same with the first tangent measured at delta = 1e-9 (relaxation noise) and repaired by the secant
#: updates: measured 224 runs (one machine); bound as ROUGH_RUNS.
NOISY_DELTA_RUNS = 500

#: The forward tangent at delta = 1e-9, measured at every iterate (a slow check): measured 1556 runs; it must
#: pay at least this many, about 7x the secant's.
FORWARD_NOISY_DELTA_RUNS = 1000

#: The dense undrained element to 3 % with the shipped settings: measured 69 and 71 runs on two machines
#: (the four points share their runs); 1.5x the larger.
UNDRAINED_RUNS = 105

#: The rough element with the settings of before against the shipped settings' runs, same session: measured
#: 1604 / 260 = 6.2 (completed) on one machine, 1340 completed on another, and a stop at its step 15 after
#: more runs than the shipped whole run once. At least this ratio; a completed run at least the next.
BEFORE_ROUGH_RATIO = 1.5
BEFORE_ROUGH_COMPLETED_RATIO = 3.0

#: The undrained element with the settings of before against the shipped settings' runs, same session:
#: measured 105 / 103 = 1.02 since the energy line search goes towards a root beyond the full step (it used
#: to halve away from it: 171 / 103 = 1.66 here, 140 / 69 and 101 / 71 on two other machines). The shipped
#: settings must not cost more than these; their gain is on the rough element (BEFORE_ROUGH_RATIO).
BEFORE_UNDRAINED_RATIO = 0.9
