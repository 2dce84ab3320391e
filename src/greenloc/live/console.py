"""The live commands' log on the console.

Every module of :mod:`greenloc.live` logs through its own :mod:`logging` logger
(``logging.getLogger(__name__)``, under :data:`LOGGER`); where ``greenloc serve`` or
``greenloc replay`` starts, :func:`log_to_console` installs the one handler that
writes each record as a line on stderr::

    2026-12-23 22:30:11 greenloc serve: connected to mqtt://127.0.0.1:1883
    replay: warning: no answer from greenloc serve within 30 s
"""

from __future__ import annotations

import logging
import sys
import time

LOGGER = "greenloc.live"
"""The logger every live module's logger is a child of."""


def console_text(record: logging.LogRecord) -> str:
    """A record's line after the time and the command: its message, after ``warning:``
    for a warning or worse."""
    text = record.getMessage()
    return f"warning: {text}" if record.levelno >= logging.WARNING else text


class _Console(logging.Handler):
    """Each record as one line on the stderr of the moment (so that a stream a caller
    swapped in, a test runner's say, gets it too)."""

    def __init__(self, command: str, timestamps: bool) -> None:
        super().__init__(logging.INFO)
        self.command = command
        self.timestamps = timestamps

    def emit(self, record: logging.LogRecord) -> None:
        try:
            when = (time.strftime("%Y-%m-%d %H:%M:%S ", time.localtime(record.created))
                    if self.timestamps else "")
            sys.stderr.write(f"{when}{self.command}: {console_text(record)}\n")
            sys.stderr.flush()
        except Exception:  # logging's rule: a failed write is reported, not raised
            self.handleError(record)


def log_to_console(command: str, *, timestamps: bool) -> None:
    """Write the live package's log to stderr from now on, one line a record:
    ``[time ]<command>: [warning: ]<message>`` (``timestamps``: the local time first);
    the handler an earlier call installed is replaced."""
    logger = logging.getLogger(LOGGER)
    for handler in [h for h in logger.handlers if isinstance(h, _Console)]:
        logger.removeHandler(handler)
    logger.addHandler(_Console(command, timestamps))
    logger.setLevel(logging.INFO)
