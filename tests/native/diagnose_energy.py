"""Diagnosis kept: the native DEM's energy balance per effect and time step.

A velocity-based tangential increment (f_t -= k_t v_t dt with Gear's predicted velocity) lost energy at
first order in dt (sticking contacts: -35 % at dt = 0.02 of the critical step, -12 % at 0.005); the
displacement-based increment the engine uses keeps kinetic + elastic + dissipated - boundary work to
about 1e-4 of the initial energy.

Run: OMP_NUM_THREADS=1 PYTHONPATH=. python3 tests/native/diagnose_energy.py
"""

import numpy as np

from tests.native.test_native_dem import ZERO, NativeDem, model, random_gas

SHEAR = np.array([[-2.0, 1.0], [0.5, 1.0]])
CASES = [
    ("elastic", dict(mu=0.0), ZERO),
    ("viscous", dict(mu=0.0, damping_ratio=0.3), ZERO),
    ("friction", dict(), ZERO),
    ("sticking", dict(mu=1e6), ZERO),
    ("cell", dict(mu=0.0), SHEAR),
    ("all", dict(damping_ratio=0.3), SHEAR),
]
for label, kw, L in CASES:
    for dt_fraction in (0.02, 0.005):
        dem = NativeDem(random_gas(packing=0.8), model(dt_fraction=dt_fraction, **kw))
        e0 = dem.kinetic_energy() + dem.elastic_energy()
        for _ in range(int(600 * 0.02 / dt_fraction)):
            dem.step(L)
        dissipated = dem.dissipated_viscous + dem.dissipated_friction
        balance = dem.kinetic_energy() + dem.elastic_energy() + dissipated - dem.boundary_work
        print(
            f"{label:9s} dt {dt_fraction}: balance error {(balance - e0) / e0:+.1e}, dissipated {dissipated / e0:.3f}"
        )
