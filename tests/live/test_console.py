"""The live commands' log lines on the console: the module loggers through the one
handler greenloc serve and greenloc replay install."""

from __future__ import annotations

import logging
import re

import pytest

from greenloc.live.console import log_to_console


def test_serve_lines_carry_the_time_and_the_command(capsys: pytest.CaptureFixture[str]
                                                    ) -> None:
    log_to_console("greenloc serve", timestamps=True)
    logging.getLogger("greenloc.live.engine").info("new device 'd' from play 0")
    logging.getLogger("greenloc.live.service").warning("--password-file p may be read")
    logging.getLogger("greenloc.live.stats").debug("not shown")
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2
    stamp = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d "
    assert re.fullmatch(stamp + "greenloc serve: new device 'd' from play 0", lines[0])
    assert re.fullmatch(stamp + "greenloc serve: warning: --password-file p may be read",
                        lines[1])


def test_replay_lines_have_no_time_and_one_handler_at_a_time(
        capsys: pytest.CaptureFixture[str]) -> None:
    log_to_console("greenloc serve", timestamps=True)
    log_to_console("replay", timestamps=False)  # replaces the first: one line a record
    logging.getLogger("greenloc.live.replay").warning("no answer")
    logging.getLogger("greenloc.live.replay").info("10 RSS readings")
    assert capsys.readouterr().err.splitlines() == ["replay: warning: no answer",
                                                    "replay: 10 RSS readings"]
