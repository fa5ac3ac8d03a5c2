"""cases: the paper's tests end to end, direct-DEM references, figures, CLI and yade-batch."""
