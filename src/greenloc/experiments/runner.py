"""Run independent tasks on local processes or a Dask cluster, resumably.

Every task carries its own seed (derived from the study seed and the task's
identity with :class:`numpy.random.SeedSequence`), so results do not depend on
the backend, the number of workers or the order in which tasks finish.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Any, Protocol

import pandas as pd
from tqdm.auto import tqdm

from greenloc.errors import GreenlocError
from greenloc.experiments.store import ResultStore


class Task(Protocol):
    """A unit of work: a stable ``key`` (file name) and a picklable call."""

    @property
    def key(self) -> str: ...

    def __call__(self) -> pd.DataFrame: ...


def default_workers() -> int:
    """All local cores."""
    return max(1, os.cpu_count() or 1)


def _init_worker() -> None:
    # one process per core: keep numba's own thread pool to one thread
    import numba

    numba.set_num_threads(1)


def _call(task: Task) -> pd.DataFrame:
    return task()


def run_tasks(tasks: Sequence[Task], store: ResultStore, *, workers: int | None = None,
              dask_scheduler: str | None = None, progress: bool = True,
              description: str = "tasks") -> list[str]:
    """Run every task not yet in ``store``; save each result as soon as it is done.

    Returns the keys of all tasks (finished before or now). Interrupting (Ctrl-C,
    a killed process) loses only the tasks in flight; running again resumes.
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise GreenlocError("task keys must be unique")
    n = workers if workers is not None else default_workers()
    if n < 1:
        raise GreenlocError(f"workers must be >= 1, got {n}")
    todo = [t for t in tasks if not store.is_done(t.key)]
    client = _connect(dask_scheduler) if dask_scheduler is not None and todo else None
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc=description,
               unit="task", disable=not progress, dynamic_ncols=True)
    try:
        for key, frame in _execute(todo, n, client):
            store.save_part(key, frame)
            bar.update(1)
    finally:
        bar.close()
        if client is not None:
            client.close()
    return keys


def _execute(tasks: Sequence[Task], n: int, client: Any) -> Iterator[tuple[str, pd.DataFrame]]:
    if not tasks:
        return
    if client is not None:
        yield from _execute_dask(tasks, client)
        return
    if n == 1 or len(tasks) == 1:
        for task in tasks:
            yield task.key, task()
        return
    yield from _execute_pool(tasks, n)


def _execute_pool(tasks: Sequence[Task], n: int) -> Iterator[tuple[str, pd.DataFrame]]:
    ctx = get_context("spawn")  # no fork of a process holding numba threads
    with ProcessPoolExecutor(max_workers=min(n, len(tasks)), mp_context=ctx,
                             initializer=_init_worker) as pool:
        pending: dict[Future[pd.DataFrame], str] = {}
        queue = list(tasks)
        # keep a bounded number of tasks in flight so finished ones are saved early
        limit = 2 * n
        try:
            while queue or pending:
                while queue and len(pending) < limit:
                    task = queue.pop(0)
                    pending[pool.submit(_call, task)] = task.key
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    key = pending.pop(fut)
                    try:
                        frame = fut.result()
                    except BrokenProcessPool as exc:
                        raise GreenlocError(
                            f"a worker process died while running task {key} ({exc}); finished "
                            "tasks are saved. From a script, start the study under "
                            "`if __name__ == '__main__':` (workers are spawned processes), or "
                            "pass workers=1") from None
                    yield key, frame
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _connect(address: str) -> Any:
    """A Dask client of the cluster at ``address``, or a clear error."""
    from distributed import Client

    try:
        return Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise GreenlocError(
            f"cannot reach the Dask scheduler at {address!r} ({exc}); check the address "
            "(for example tcp://host:8786) and that the scheduler is running") from None


def _execute_dask(tasks: Sequence[Task], client: Any) -> Iterator[tuple[str, pd.DataFrame]]:
    from distributed import as_completed

    futures = {client.submit(_call, t, key=f"greenloc-{t.key}", pure=False): t.key
               for t in tasks}
    for fut in as_completed(list(futures), loop=client.loop):
        yield futures[fut], fut.result()
