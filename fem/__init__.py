"""fem: a standalone NumPy/SciPy quasi-static finite-strain (total Lagrangian) FEM.

It never imports YADE or ``coupling``: materials are arguments honouring the Material protocol.
"""
