"""One base exception for everything the user can fix by changing their input."""

from __future__ import annotations


class ArmcalError(ValueError):
    """Bad input: a file, field or value that is not what armcal expects.

    The message is one line that names the source (file, row, field) and says what was
    expected. The CLI prints it and exits with status 2.
    """


class RankDeficientError(ArmcalError):
    """The data cannot identify what was asked (e.g. too few touches for the unknowns)."""
