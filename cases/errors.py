"""The one exceptions module of ``cases``.

Every problem with a case (its file, an override, its boundary conditions, its mesh) is a
``CaseError`` whose message is one line naming the bad value and what was expected; the CLI
prints it and exits with status 2.
"""

from __future__ import annotations


class CaseError(ValueError):
    """A case file, override or command line that cannot be run as given (CLI exit status 2)."""

    def __init__(self, message: str) -> None:
        # One line whatever the cause: the CLI prints it as is.
        super().__init__(" ".join(str(message).split()))


class RunFolderError(CaseError):
    """The output folder cannot be used (exists and is not a finished run, or cannot be written)."""
