"""The one exception type that greenloc raises for bad input."""

from __future__ import annotations


class GreenlocError(ValueError):
    """Bad input or configuration, with a message that says what to do.

    Every check at a boundary of the package (files, command line, public API)
    raises this type; the command line turns it into a one-line message and exit
    code 2.
    """
