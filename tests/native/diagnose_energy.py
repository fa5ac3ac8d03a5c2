"""Diagnosis kept (STYLE: keep the script that showed it): the energy balance of the native DEM per effect
and time step. A velocity-based tangential increment lost energy at first order in dt under Gear; the
displacement-based one keeps the balance to about 1e-4. Run: PYTHONPATH=. python3 tests/native/diagnose_energy.py"""
import sys; sys.path.insert(0,'tests/native')
import numpy as np
from test_native_dem import *
for label,kw,L in [("none",dict(mu=0.0),ZERO),("visc",dict(mu=0.0,damping_ratio=0.3),ZERO),("fric",dict(),ZERO),
                   ("cell",dict(mu=0.0),np.array([[-2.0, 1.0], [0.5, 1.0]])),("all",dict(damping_ratio=0.3),np.array([[-2.0, 1.0], [0.5, 1.0]]))]:
  for dtf in (0.02,0.005):
    dem = NativeDem(random_gas(packing=0.8), model(dt_fraction=dtf, **kw))
    e0 = dem.kinetic_energy() + dem.elastic_energy()
    for _ in range(int(600*0.02/dtf)):
        dem.step(L)
    bal = dem.kinetic_energy() + dem.elastic_energy() + dem.dissipated_viscous + dem.dissipated_friction - dem.boundary_work
    print(label, dtf, (bal-e0)/e0, dem.dissipated_viscous/e0, dem.dissipated_friction/e0, dem.boundary_work/e0)
