"""Ctrl-C while the workers compile: the study's kernels from an empty numba cache
(``NUMBA_CACHE_DIR`` a fresh folder for the study's process and its workers), as on
a fresh clone. The interrupt ends the study within 2 s, with one line and exit code
130, every worker gone, and the study resumable.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from greenloc.experiments.runner import RESUME_HINT
from tests.experiments.test_runner import (
    _alive,
    _assert_gone,
    _children,
    _cleanup,
    communicate,
    study_process,
)

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

WITHIN_S = 2.0
"""Seconds from Ctrl-C to the study's exit (the issue's bound)."""
MESSAGE = ("greenloc: interrupted; finished tasks are saved, run the same command again to "
           "resume")


def _ignores_sigint(pid: int) -> bool:
    """Whether ``pid`` ignores SIGINT (a worker whose initializer ran: it compiles the
    kernels, or runs its task, next)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    ignored = int(next(line.split()[1] for line in status.splitlines()
                       if line.startswith("SigIgn:")), 16)
    return bool(ignored & (1 << (signal.SIGINT - 1)))


def _cold_study(out: Path, cache: Path) -> subprocess.Popen[bytes]:
    cache.mkdir()
    return study_process(out, env={**os.environ, "NUMBA_CACHE_DIR": str(cache)})


def _workers_compiling(proc: subprocess.Popen[bytes]) -> list[int]:
    """The study's processes once both workers are up (their kernels not yet in the
    empty cache: they compile them now)."""
    deadline = time.monotonic() + 120
    while True:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the workers did not start in 120 s"
        children = _children(proc.pid)
        if sum(map(_ignores_sigint, children)) >= 2:
            return children
        time.sleep(0.02)


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_while_the_workers_compile_ends_at_once(tmp_path: Path, presses: int) -> None:
    cache = tmp_path / "numba-cache"
    proc = _cold_study(tmp_path / "o", cache)
    children: list[int] = []
    try:
        children = _workers_compiling(proc)
        start = time.monotonic()
        for _ in range(presses):
            os.killpg(proc.pid, signal.SIGINT)  # like a terminal: the whole process group
            time.sleep(0.05)
        stderr = communicate(proc, 30)
        took = time.monotonic() - start
        assert took < WITHIN_S, (took, stderr)
        assert proc.returncode in (130, -signal.SIGINT), stderr
        lines = stderr.decode().strip().splitlines()
        if presses == 1:
            assert lines == [MESSAGE], stderr
        else:  # the second press: at once, during the shutdown or after it
            assert set(lines) <= {MESSAGE, f"greenloc: SIGINT again: exiting now; {RESUME_HINT}"}
            assert lines or proc.returncode == -signal.SIGINT, stderr
        _assert_gone(children, within_s=WITHIN_S)
    finally:
        _cleanup(proc, children)


def test_ctrl_c_while_workers_start_from_a_cold_cache_prints_one_line(tmp_path: Path) -> None:
    proc = _cold_study(tmp_path / "o", tmp_path / "numba-cache")
    children: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(children) < 2 and time.monotonic() < deadline and proc.poll() is None:
            children = _children(proc.pid)
            time.sleep(0.01)
        start = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        stderr = communicate(proc, 30)
        assert time.monotonic() - start < WITHIN_S, stderr
        assert proc.returncode == 130, stderr
        assert stderr.decode().strip().splitlines() == [MESSAGE]
        _assert_gone(children, within_s=WITHIN_S)
        assert not [p for p in children if _alive(p)]
    finally:
        _cleanup(proc, children)
