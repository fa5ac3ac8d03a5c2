"""yade_rev: one periodic 2D granular REV simulated by YADE 2023.02a.

This package owns everything YADE: no other package imports ``yade`` except through it.
Importing it locates YADE (a clear error names the fix when it is missing); YADE itself is
loaded on first use, with one OpenMP thread per process unless told otherwise.
"""

from yade_rev._finder import YADE_PATH, YadeNotFoundError, set_threads, yade

__all__ = ["YADE_PATH", "YadeNotFoundError", "set_threads", "yade"]
