"""coupling: one YADE REV per Gauss point as a ``fem`` Material (paper section 2.2, eqs. 5-6)."""
