"""Run independent tasks on local processes or a Dask cluster, resumably.

Every task carries its own seed (derived from the study seed and the task's
place in the study with :class:`numpy.random.SeedSequence`), so results do not
depend on the backend, the number of workers or the order in which tasks finish.

Data that every task needs (``shared``) travel once per worker, not once per
task: in the initializer of each local worker process, or scattered once to
every Dask worker. A bounded number of tasks is in flight at any time, and each
result is saved (and released) as soon as it arrives.

Interruption: the first SIGINT (Ctrl-C) or SIGTERM cancels the pending tasks,
stops the workers at once and raises :class:`KeyboardInterrupt`; finished tasks
stay saved. A second signal during that shutdown exits the process at once. The
local workers die with the main process, even when it is killed (SIGKILL).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import re
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from multiprocessing import util as mp_util
from types import FrameType
from typing import Any, Protocol

import pandas as pd
from tqdm.auto import tqdm

from greenloc.errors import GreenlocError
from greenloc.experiments.store import SEP, ResultStore, StoreSet
from greenloc.processes import stop_pool

RESUME_HINT = "finished tasks are saved; run the same command again to resume"
_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_WATCH_PARENT_S = 0.5
_WAIT_S = 0.25
"""Longest wait for a task without the main thread running Python: a Ctrl-C that the
kernel hands to another of its threads (pyarrow's, say) is acted on at the main
thread's next bytecode, not when a task next finishes."""
_ADDRESS = re.compile(
    r"^(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-_]*)"
    r":(?P<port>\d{1,5})/?$")
_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


class Task(Protocol):
    """A unit of work: a stable ``key`` (file name) and a picklable call.

    The call receives the run's shared data (``None`` when there are none) and
    returns the task's records.
    """

    @property
    def key(self) -> str: ...

    def __call__(self, shared: Any) -> pd.DataFrame: ...


class TaskStore(Protocol):
    """Where finished tasks are saved (:class:`~greenloc.experiments.store.ResultStore`,
    or a :class:`~greenloc.experiments.store.StoreSet` of several)."""

    identity: str

    def is_done(self, key: str) -> bool: ...

    def save_part(self, key: str, frame: pd.DataFrame) -> None: ...


@dataclass(frozen=True)
class _Routed:
    """A study's task in a batch of several studies': its key prefixed by the study's
    label (:class:`~greenloc.experiments.store.StoreSet`)."""

    label: str
    task: Task

    @property
    def key(self) -> str:
        return f"{self.label}{SEP}{self.task.key}"

    def __call__(self, shared: Any) -> pd.DataFrame:
        return self.task(shared)


def run_task_batches(batches: Sequence[tuple[str, Sequence[Task], ResultStore]], *,
                     shared: Any = None, workers: int | None = None,
                     dask_scheduler: str | None = None, progress: bool = True,
                     description: str = "tasks") -> list[list[str]]:
    """Run the tasks of several studies as one batch, as :func:`run_tasks` runs one's.

    ``batches`` holds each study's label, tasks and store; one pool of workers (or one
    Dask client) runs them all, and each task's records go to its own study's store.
    Returns each study's task keys, in the order of ``batches``.
    """
    stores = StoreSet({label: store for label, _, store in batches})
    if len(stores.stores) != len(batches):
        raise GreenlocError("each study of a batch needs its own label")
    run_tasks([_Routed(label, t) for label, tasks, _ in batches for t in tasks], stores,
              shared=shared, workers=workers, dask_scheduler=dask_scheduler,
              progress=progress, description=description)
    return [[t.key for t in tasks] for _, tasks, _ in batches]


def default_workers() -> int:
    """All local cores."""
    return max(1, os.cpu_count() or 1)


def run_tasks(tasks: Sequence[Task], store: TaskStore, *, shared: Any = None,
              workers: int | None = None, dask_scheduler: str | None = None,
              progress: bool = True, description: str = "tasks") -> list[str]:
    """Run every task not yet in ``store``; save each result as soon as it is done.

    Parameters
    ----------
    tasks : sequence of Task
        The run's tasks (unique keys).
    store : ResultStore or StoreSet
        Where finished tasks are saved; its identity names the tasks on Dask.
    shared : object, optional
        Data every task receives as its argument, sent once to each worker.
    workers : int, optional
        Local worker processes (default: all cores; 1 runs in this process).
    dask_scheduler : str, optional
        Address of a Dask scheduler to run the tasks on instead.
    progress : bool
        Show a progress bar.
    description : str
        The progress bar's label.

    Returns
    -------
    list of str
        The keys of all tasks (finished before or now). Interrupting (Ctrl-C,
        SIGTERM, a killed process) loses only the tasks in flight; running again
        resumes.
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise GreenlocError("task keys must be unique")
    n = workers if workers is not None else default_workers()
    if n < 1:
        raise GreenlocError(f"workers must be >= 1, got {n}")
    if dask_scheduler is not None:
        check_address(dask_scheduler)
    todo = [t for t in tasks if not store.is_done(t.key)]
    with _interruptible(), _dask_client(dask_scheduler if todo else None) as client:
        bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc=description,
                   unit="task", disable=not progress, dynamic_ncols=True)
        results = _execute(todo, n, shared, client, store.identity)
        try:
            for key, frame in results:
                store.save_part(key, frame)
                bar.update(1)
        finally:
            results.close()  # stop the workers now, not when the generator is collected
            bar.close()
    return keys


# ----------------------------------------------------------------------------- signals


@contextlib.contextmanager
def _interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt once; a second one exits at once.

    Only signals left at their default handling are taken over (a process that
    ignores SIGINT keeps ignoring it), only from the main thread, and the previous
    handlers are restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    defaults = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
    previous = {s: signal.getsignal(s) for s in defaults}
    ours = [s for s, handler in previous.items() if handler is defaults[s]]

    def exit_now(signum: int, frame: FrameType | None) -> None:
        os.write(2, f"greenloc: {signal.Signals(signum).name} again: exiting now; "
                    f"{RESUME_HINT}\n".encode())
        _kill_workers()
        os._exit(128 + signum)

    def interrupt(signum: int, frame: FrameType | None) -> None:
        for s in ours:
            signal.signal(s, exit_now)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    for s in ours:
        signal.signal(s, interrupt)
    try:
        yield
    finally:
        for s in ours:
            signal.signal(s, previous[s])


# ----------------------------------------------------------------------------- execution


def _execute(tasks: Sequence[Task], n: int, shared: Any, client: Any,
             identity: str) -> Generator[tuple[str, pd.DataFrame], None, None]:
    if not tasks:
        return
    if client is not None:
        yield from _execute_dask(tasks, client, shared, identity)
    elif n == 1 or len(tasks) == 1:
        for task in tasks:
            yield task.key, task(shared)
    else:
        yield from _execute_pool(tasks, n, shared)


_SHARED: Any = None
"""In a local worker process: the run's shared data, set by the initializer."""


def _init_worker(parent_pid: int, shared: Any) -> None:
    """Initializer of a local worker: die with the parent, one numba thread, shared data."""
    global _SHARED
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C
    import numba

    numba.set_num_threads(1)  # one process per core
    _SHARED = shared


def _die_with_parent(parent_pid: int) -> None:
    """End this process when ``parent_pid`` ends, even by SIGKILL.

    On Linux the kernel sends SIGKILL at once (``PR_SET_PDEATHSIG``); everywhere
    a watchdog thread also exits when the parent changes (the orphan is adopted).
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    threading.Thread(target=_watch_parent, args=(parent_pid, _WATCH_PARENT_S),
                     name="greenloc-parent-watchdog", daemon=True).start()


def _watch_parent(parent_pid: int, poll_s: float) -> None:
    """Exit this process (code 1) as soon as its parent is not ``parent_pid``."""
    while os.getppid() == parent_pid:
        time.sleep(poll_s)
    os._exit(1)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Hold SIGINT back meanwhile (delivered after): the workers started meanwhile
    begin with it blocked, so that a Ctrl-C while they start up (before their
    initializer ignores it) does not print their tracebacks.

    The mask holds it back from this thread only: a Ctrl-C sent to the process can
    land in another thread (the executor's, numba's), whose C handler would still
    have Python raise it here, in the middle of writing a new worker's start-up data
    (the worker then dies reading it, with a traceback). So the Python handler
    defers it too, and the signal is raised again once the block ends."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    main = threading.current_thread() is threading.main_thread()
    caught: list[int] = []
    handler = signal.getsignal(signal.SIGINT)
    if main:
        signal.signal(signal.SIGINT, lambda signum, _frame: caught.append(signum))
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
        if main:
            signal.signal(signal.SIGINT, handler)
            if caught:
                signal.raise_signal(signal.SIGINT)


_POOLS: set[ProcessPoolExecutor] = set()
"""The local pools running now (what a second Ctrl-C kills before exiting)."""


def _kill_workers() -> None:
    """Kill every worker of the running pools, then unlink the pools' semaphores, as
    the exit that ``os._exit`` skips would (else multiprocessing's resource tracker
    reports them leaked, in lines of its own, after this process is gone)."""
    for pool in list(_POOLS):
        for process in list((pool._processes or {}).values()):
            with contextlib.suppress(OSError, ValueError):
                process.kill()
    # the semaphores' finalizers (exit priority 0; the queues' joins, below 0, wait)
    mp_util._run_finalizers(0)  # type: ignore[attr-defined]


def _call(task: Task) -> pd.DataFrame:
    return task(_SHARED)


def _execute_pool(tasks: Sequence[Task], n: int,
                  shared: Any) -> Iterator[tuple[str, pd.DataFrame]]:
    pending: dict[Future[pd.DataFrame], str] = {}
    queue = deque(tasks)
    # keep a bounded number of tasks in flight so finished ones are saved early
    limit = 2 * n
    with _local_pool(min(n, len(tasks)), shared) as pool:
        while queue or pending:
            while queue and len(pending) < limit:
                task = queue.popleft()
                with _sigint_blocked():  # a worker started here inherits the block
                    pending[pool.submit(_call, task)] = task.key
            done, _ = wait(pending, timeout=_WAIT_S, return_when=FIRST_COMPLETED)
            for fut in done:
                key = pending.pop(fut)
                yield key, _pool_result(fut, key)


@contextlib.contextmanager
def _local_pool(n: int, shared: Any) -> Iterator[ProcessPoolExecutor]:
    """``n`` local workers (spawned: no fork of a process holding numba threads).
    Left normally, it waits for them to end; left on an exception (Ctrl-C, its
    generator closed early) it kills them at once (:func:`~greenloc.processes.stop_pool`)."""
    pool = ProcessPoolExecutor(max_workers=n, mp_context=get_context("spawn"),
                               initializer=_init_worker, initargs=(os.getpid(), shared))
    _POOLS.add(pool)
    try:
        yield pool
    except BaseException:
        stop_pool(pool)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        _POOLS.discard(pool)


def _pool_result(fut: Future[pd.DataFrame], key: str) -> pd.DataFrame:
    try:
        return fut.result()
    except BrokenProcessPool as exc:
        raise GreenlocError(
            f"a worker process died while running task {key} ({exc}); {RESUME_HINT}. From a "
            "script, start the study under `if __name__ == '__main__':` (workers are spawned "
            "processes), or pass workers=1") from None


@contextlib.contextmanager
def in_background(call: Callable[..., Any], *args: Any) -> Iterator[Future[Any]]:
    """``call(*args)`` run by a process of its own (spawned, a local worker as the pools'
    are) while the caller goes on; ``result()`` of the future waits for it and raises
    what it raised. Leaving on an exception (Ctrl-C) kills that process at once.
    ``call`` is a module-level function, its arguments picklable."""
    with _local_pool(1, None) as pool:
        with _sigint_blocked():  # the process starts here, with SIGINT held back
            future = pool.submit(call, *args)
        yield future


# ----------------------------------------------------------------------------- Dask


class DaskSchedulerLost(GreenlocError):
    """The connection to the Dask scheduler was lost during a run."""


@contextlib.contextmanager
def _dask_client(address: str | None) -> Iterator[Any]:
    """A client of the Dask cluster at ``address`` (``None`` without one), then closed.

    The client's own log is muted meanwhile: its failures reach the user as one
    error line. After a lost scheduler it stays muted, as the client's
    reconnection, in its own thread, reports its end after the run returns.
    """
    if address is None:
        yield None
        return
    import distributed  # noqa: F401 - sets up its loggers' levels, muted below

    log = logging.getLogger("distributed.client")
    level = log.level
    log.setLevel(logging.CRITICAL)
    lost = False
    try:
        client = _connect(address)
        try:
            yield client
        except DaskSchedulerLost:
            lost = True
            raise
        finally:
            client.close()
    finally:
        if not lost:
            log.setLevel(level)


def check_address(address: str) -> None:
    """A clear error for a scheduler address that cannot be one."""
    match = _ADDRESS.match(address.strip())
    if (match is None or (match["scheme"] or "tcp") not in _SCHEMES
            or not 0 < int(match["port"]) < 65536):
        raise GreenlocError(
            f"malformed Dask scheduler address {address!r}: expected SCHEME://HOST:PORT with "
            f"scheme {', '.join(_SCHEMES)} (for example tcp://10.0.0.5:8786)")


def check_scheduler(address: str) -> None:
    """Refuse, before anything is written, a scheduler address that cannot be one, or
    a cluster that cannot be reached or runs another greenloc version (a client is
    connected once and closed)."""
    check_address(address)
    with _dask_client(address):
        pass


def _connect(address: str) -> Any:
    """A Dask client of the cluster at ``address``, or a clear error."""
    from distributed import Client

    try:
        client = Client(address.strip(), timeout="10s", set_as_default=False)
    except Exception as exc:  # any failure to connect is the user's to fix
        raise GreenlocError(
            f"cannot reach the Dask scheduler at {address!r} ({type(exc).__name__}: {exc}); "
            "check the address (for example tcp://host:8786) and that the scheduler is "
            "running") from None
    try:
        _check_versions(client)
    except BaseException:
        client.close()
        raise
    return client


def _greenloc_version() -> str:
    from greenloc import __version__

    return __version__


def _check_versions(client: Any) -> None:
    """Every Dask worker must run this process's greenloc version."""
    here = _greenloc_version()
    try:
        versions = client.run(_greenloc_version)
    except Exception as exc:  # a worker without greenloc fails to import it
        raise GreenlocError(
            f"the Dask workers cannot run greenloc ({type(exc).__name__}: {exc}); install "
            f"greenloc {here} on every worker") from None
    other = sorted(f"{w} has {v}" for w, v in versions.items() if v != here)
    if other:
        raise GreenlocError(
            f"Dask workers run another greenloc version than this process ({here}): "
            f"{'; '.join(other[:3])}; install greenloc {here} on every worker")


def _call_remote(task: Task, shared: Any) -> pd.DataFrame:
    """Run ``task`` on a Dask worker, with numba on one thread like a local worker."""
    import numba

    numba.set_num_threads(1)
    return task(shared)


def _execute_dask(tasks: Sequence[Task], client: Any, shared: Any,
                  identity: str) -> Iterator[tuple[str, pd.DataFrame]]:
    from distributed import as_completed

    address = client.scheduler.address
    try:
        # a list of one: scatter would split a dict or a list into one future per item
        ref = (client.scatter([shared], broadcast=True, hash=False)[0] if shared is not None
               else None)
        limit = 2 * max(1, sum(client.nthreads().values()))
    except (OSError, TimeoutError, CancelledError) as exc:
        raise _lost(address, exc) from None
    queue = deque(tasks)
    pending: dict[Any, str] = {}
    ready = as_completed(loop=client.loop)

    def submit_more() -> None:
        while queue and len(pending) < limit:
            task = queue.popleft()
            # the key names the run's identity: two runs never share a result
            fut = client.submit(_call_remote, task, ref, key=f"greenloc-{identity[:16]}-"
                                f"{task.key}", pure=False)
            pending[fut] = task.key
            ready.add(fut)

    try:
        submit_more()
        for fut in ready:
            key = pending.pop(fut)
            yield key, _dask_result(fut, key, address)
            fut.release()  # saved: the cluster may forget it
            submit_more()
    finally:
        with contextlib.suppress(Exception):  # best effort: the scheduler may be gone
            if pending:
                client.cancel(list(pending))
            if ref is not None:
                ref.release()


def _dask_result(fut: Any, key: str, address: str) -> pd.DataFrame:
    from distributed import KilledWorker

    try:
        return fut.result()
    except CancelledError as exc:
        raise _lost(address, exc) from None
    except KilledWorker as exc:
        raise GreenlocError(
            f"task {key} killed the Dask workers that ran it ({exc}); check their memory; "
            f"{RESUME_HINT}") from None


def _lost(address: str, exc: BaseException) -> DaskSchedulerLost:
    reason = getattr(exc, "reason", None) or (str(exc).splitlines() or [type(exc).__name__])[0]
    return DaskSchedulerLost(f"lost the Dask scheduler at {address} ({reason}); {RESUME_HINT}")
