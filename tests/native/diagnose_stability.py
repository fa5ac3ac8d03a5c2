"""Diagnosis kept: the native DEM's stability against the time step and the damping ratio.

Loads YADE's consolidated sample (N discs, seed S) on the native engine, compresses it by 1e-3 over 1000
REV steps, relaxes 200, and prints the unbalanced-force ratio and kinetic energy for dt = timestep x
(1, 1/2, 1/4) and beta = (1, 0.5, 0). Measured (64 discs, seed 11): beta = 1 blows up at dt, stays at
1e-2 at dt / 2 and relaxes to 4e-5 at dt / 4; hence yade_rev.native.rev.SUBSTEPS = 4.

Run: OMP_NUM_THREADS=1 PYTHONPATH=. python3 tests/native/diagnose_stability.py 64 11
"""

import dataclasses
import sys

import numpy as np

from yade_rev import RevSpec
from yade_rev.factory import yade_reference_sample
from yade_rev.native import NativeDem
from yade_rev.native.rev import contact_model

spec = dataclasses.replace(RevSpec(n_discs=int(sys.argv[1]), seed=int(sys.argv[2])), engine="native")
sample = yade_reference_sample(spec)
for frac in (1.0, 0.5, 0.25):
    for beta in (1.0, 0.5, 0.0):
        model = dataclasses.replace(contact_model(spec), dt=spec.timestep * frac, damping_ratio=beta)
        dem = NativeDem(sample, model, track_energy=False)
        L = np.diag([0.0, -1e-3 / (1000 * spec.timestep)])
        for _ in range(int(1000 / frac)):
            dem.step(L)
        for _ in range(int(200 / frac)):
            dem.step(0 * L)
        print(f"dt x {frac}, beta {beta}: unbalanced {dem.unbalanced():.2e}, kinetic {dem.kinetic_energy():.2e}")
