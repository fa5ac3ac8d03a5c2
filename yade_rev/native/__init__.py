"""yade_rev.native: an independent vectorised NumPy 2D DEM of the paper's micro model (no YADE).

It cross-checks the YADE REV: the same discs, contact law and periodic cell, but its own
integrator (Gear's third-order predictor-corrector), its own contact bookkeeping and its own cell
kinematics. It never imports YADE nor any module of yade_rev that does (tests/test_foundation.py):
samples come in and go out as plain arrays (:class:`Sample`; YADE's side is ``yade_rev.export``).
See README.md in this folder for what differs from YADE by construction.
"""

from yade_rev.native.engine import COULOMB_LIMITS, ContactModel, Forces, NativeDem
from yade_rev.native.sample import Sample

__all__ = ["COULOMB_LIMITS", "ContactModel", "Forces", "NativeDem", "Sample"]
