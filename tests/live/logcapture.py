"""The live package's log lines in a list, as the console shows them after the time and
the command (greenloc.live.console)."""

from __future__ import annotations

import logging

from greenloc.live.console import LOGGER, console_text


class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(console_text(record))


def live_log() -> list[str]:
    """A list that every line the live package logs from now on goes to (the list an
    earlier call gave gets no more)."""
    logger = logging.getLogger(LOGGER)
    for handler in [h for h in logger.handlers if isinstance(h, _Lines)]:
        logger.removeHandler(handler)
    handler = _Lines()
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    return handler.lines
