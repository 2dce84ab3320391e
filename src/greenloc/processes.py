"""Stopping a local process pool at once: the studies' workers and the report's drawing
processes alike."""

from __future__ import annotations

import threading
from concurrent.futures import ProcessPoolExecutor

STOP_WORKER_S = 5.0
"""Longest wait for a killed worker (and the executor's thread) to end."""


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Kill the workers at once, whatever they are doing (running a task, compiling
    the kernels, starting up): their tasks in flight are lost either way, and a worker
    busy in compiled code would answer a gentler signal only when done. The executor
    then fails the pending tasks itself (cancelling them first would have its thread
    fail on them, with a traceback, in Python 3.11).

    The executor's thread is waited for too: left running, it could close its wake-up
    pipe while the interpreter's exit writes to it (a race of Python 3.11's
    ``concurrent.futures``), which prints an ``OSError`` traceback after the one line."""
    # the executor has no public handle on its processes or its thread; without ending
    # the processes, shutdown waits for the running tasks
    processes = list((pool._processes or {}).values())
    manager: threading.Thread | None = getattr(pool, "_executor_manager_thread", None)
    for process in processes:
        process.kill()
    pool.shutdown(wait=False)
    for process in processes:
        process.join(STOP_WORKER_S)
    if manager is not None:
        manager.join(STOP_WORKER_S)
