"""Side by side with YADE's own FEMxDEM (escript): adapter, runner, report (bench/peer/README.md)."""
