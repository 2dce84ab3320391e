"""The task runner: shared data sent once, Dask hygiene, interruption, no leaked process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from click.testing import CliRunner

from greenloc.cli import main
from greenloc.errors import GreenlocError
from greenloc.experiments import runner
from greenloc.experiments.config import SimulationConfig
from greenloc.experiments.runner import RESUME_HINT, run_task_batches, run_tasks
from greenloc.experiments.simulation import run_simulation
from greenloc.experiments.store import ResultStore, StoreSet
from greenloc.processes import stop_pool

TINY = SimulationConfig(aps=(5,), cells=(10,), coverage=(0.5,), layouts=2, plays=3, steps=10,
                        policies=("greedy",))
SHARED = {"offset": 1000, "payload": list(range(50_000))}


@dataclass(frozen=True)
class ProbeTask:
    """Reports what it sees on the worker: the shared data and numba's thread count."""

    index: int
    seconds: float = 0.0

    @property
    def key(self) -> str:
        return f"probe{self.index:03d}"

    def __call__(self, shared: Any) -> pd.DataFrame:
        import numba

        time.sleep(self.seconds)
        return pd.DataFrame({"index": [self.index], "value": [self.index + shared["offset"]],
                             "n_payload": [len(shared["payload"])],
                             "numba_threads": [numba.get_num_threads()], "pid": [os.getpid()]})


@dataclass(frozen=True)
class ExitTask:
    """Kills the worker process that runs it."""

    @property
    def key(self) -> str:
        return "exit"

    def __call__(self, shared: Any) -> pd.DataFrame:
        os._exit(3)


def _store(tmp_path: Path, name: str = "o") -> ResultStore:
    return ResultStore(tmp_path / name, {"test": {"name": name}})


def _probe(tmp_path: Path, n: int = 4, **kwargs: Any) -> pd.DataFrame:
    store = _store(tmp_path)
    keys = run_tasks([ProbeTask(i) for i in range(n)], store, shared=SHARED, progress=False,
                     **kwargs)
    return store.gather(keys, ["index"])


# ----------------------------------------------------------------------- shared data


def test_shared_data_reach_every_task_serial_and_pool(tmp_path: Path) -> None:
    serial = _probe(tmp_path / "serial", workers=1)
    assert serial["value"].tolist() == [1000, 1001, 1002, 1003]
    assert (serial["n_payload"] == 50_000).all()
    pool = _probe(tmp_path / "pool", workers=2)
    pd.testing.assert_frame_equal(serial.drop(columns=["numba_threads", "pid"]),
                                  pool.drop(columns=["numba_threads", "pid"]))
    assert (pool["numba_threads"] == 1).all()
    assert os.getpid() not in set(pool["pid"])


def test_a_batch_of_studies_saves_each_task_in_its_own_store(tmp_path: Path) -> None:
    first, second = _store(tmp_path, "first"), _store(tmp_path / "deeper", "second")
    keys = run_task_batches(
        [("first", [ProbeTask(i) for i in range(3)], first),
         ("deeper/second", [ProbeTask(i) for i in range(2, 5)], second)],
        shared=SHARED, workers=2, progress=False)
    assert keys == [["probe000", "probe001", "probe002"], ["probe002", "probe003", "probe004"]]
    assert sorted(p.stem for p in (first.root / "parts").iterdir()) == keys[0]
    assert sorted(p.stem for p in (second.root / "parts").iterdir()) == keys[1]
    both = second.gather(keys[1], ["index"])
    assert both["value"].tolist() == [1002, 1003, 1004]
    pids = set(first.gather(keys[0], ["index"])["pid"]) | set(both["pid"])
    assert len(pids) <= 2  # one pool for both studies
    stamps = {p: p.stat().st_mtime_ns for p in (first.root / "parts").iterdir()}
    run_task_batches([("first", [ProbeTask(i) for i in range(3)], first)], shared=SHARED,
                     workers=1, progress=False)
    assert stamps == {p: p.stat().st_mtime_ns for p in (first.root / "parts").iterdir()}


def test_a_batch_needs_distinct_labels(tmp_path: Path) -> None:
    with pytest.raises(GreenlocError, match="its own label"):
        run_task_batches([("a", [ProbeTask(0)], _store(tmp_path, "x")),
                          ("a", [ProbeTask(1)], _store(tmp_path, "y"))], progress=False)
    with pytest.raises(GreenlocError, match="names no store"):
        StoreSet({"a": _store(tmp_path, "z")}).is_done("b/probe000")


class _CountingPool(ProcessPoolExecutor):
    """A pool that records how many submitted tasks are unfinished at each submit."""

    in_flight: list[int] = []  # noqa: RUF012 - a class-level record for the test

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._mine: list[Any] = []

    def submit(self, *args: Any, **kwargs: Any) -> Any:
        fut = super().submit(*args, **kwargs)
        self._mine.append(fut)
        _CountingPool.in_flight.append(sum(not f.done() for f in self._mine))
        return fut


def test_pool_keeps_a_bounded_number_of_tasks_in_flight(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner, "ProcessPoolExecutor", _CountingPool)
    _CountingPool.in_flight = []
    store = _store(tmp_path)
    run_tasks([ProbeTask(i, 0.05) for i in range(12)], store, shared=SHARED, workers=2,
              progress=False)
    assert len(_CountingPool.in_flight) == 12
    assert max(_CountingPool.in_flight) <= 4


def test_dead_worker_is_one_clear_error(tmp_path: Path) -> None:
    store = _store(tmp_path)
    with pytest.raises(GreenlocError, match="a worker process died while running task"):
        run_tasks([ExitTask(), ProbeTask(0)], store, shared=SHARED, workers=2, progress=False)


def test_a_stopped_pool_leaves_no_executor_thread_running() -> None:
    """Left running, the executor's thread can close its wake-up pipe while the
    interpreter's exit writes to it (Python 3.11): an OSError traceback after the one
    line of an interrupted study."""
    from multiprocessing import get_context

    pool = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"))
    busy = pool.submit(time.sleep, 60)
    deadline = time.monotonic() + 60
    while not busy.running():
        assert time.monotonic() < deadline, "the task did not start in 60 s"
        time.sleep(0.01)
    manager = pool._executor_manager_thread  # type: ignore[attr-defined]
    processes = list(pool._processes.values())
    stop_pool(pool)
    assert manager is not None and not manager.is_alive()
    assert not [p for p in processes if p.is_alive()]


def _raise_greenloc(message: str) -> None:
    raise GreenlocError(message)


def test_a_call_in_the_background_returns_or_raises_what_it_did() -> None:
    with runner.in_background(os.getpid) as pid:
        assert pid.result() != os.getpid()
    with runner.in_background(_raise_greenloc, "bad records") as failed:
        with pytest.raises(GreenlocError, match="bad records"):
            failed.result()


def test_leaving_on_an_error_kills_the_background_process_at_once() -> None:
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt), runner.in_background(time.sleep, 60) as busy:
        deadline = time.monotonic() + 60
        while not busy.running():
            assert time.monotonic() < deadline, "the call did not start in 60 s"
            time.sleep(0.01)
        [pool] = runner._POOLS
        processes = list(pool._processes.values())  # type: ignore[union-attr]
        raise KeyboardInterrupt
    assert time.monotonic() - start < 30
    assert processes and not [p for p in processes if p.is_alive()]
    assert not runner._POOLS


def test_watchdog_ends_an_orphaned_worker() -> None:
    """The watchdog exits as soon as the parent is not the one it was started by."""
    code = ("import os; from greenloc.experiments.runner import _watch_parent; "
            "_watch_parent(os.getppid() + 1, 0.05)")
    proc = subprocess.run([sys.executable, "-c", code], timeout=60, check=False)
    assert proc.returncode == 1


# ----------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as local:
        yield local


def test_dask_scatters_shared_data_once(tmp_path: Path, cluster: Any,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from distributed import Client, Future

    scattered: list[Any] = []
    submitted: list[tuple[Any, ...]] = []
    scatter, submit = Client.scatter, Client.submit

    def count_scatter(self: Any, data: Any, *args: Any, **kwargs: Any) -> Any:
        scattered.append(data)
        return scatter(self, data, *args, **kwargs)

    def record_submit(self: Any, *args: Any, **kwargs: Any) -> Any:
        submitted.append(args)
        return submit(self, *args, **kwargs)

    monkeypatch.setattr(Client, "scatter", count_scatter)
    monkeypatch.setattr(Client, "submit", record_submit)
    dask = _probe(tmp_path, n=6, dask_scheduler=cluster.scheduler_address)
    assert len(scattered) == 1 and scattered[0] == [SHARED]
    assert len(submitted) == 6
    # every task gets the one scattered future, not a copy of the data
    refs = {args[2] for args in submitted}
    assert len(refs) == 1 and isinstance(refs.pop(), Future)
    assert dask["value"].tolist() == [1000 + i for i in range(6)]
    assert (dask["numba_threads"] == 1).all()


def test_two_concurrent_studies_on_one_cluster_keep_their_records(tmp_path: Path,
                                                                  cluster: Any) -> None:
    configs = {"a": SimulationConfig(**{**TINY.to_dict(), "seed": 1}),
               "b": SimulationConfig(**{**TINY.to_dict(), "seed": 2})}
    serial = {k: run_simulation(c, tmp_path / f"serial-{k}", workers=1, progress=False)
              for k, c in configs.items()}
    assert not serial["a"].equals(serial["b"])
    results: dict[str, pd.DataFrame] = {}
    errors: list[BaseException] = []

    def study(name: str) -> None:
        try:
            results[name] = run_simulation(configs[name], tmp_path / f"dask-{name}",
                                           dask_scheduler=cluster.scheduler_address,
                                           progress=False)
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=study, args=(k,)) for k in configs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    for name in configs:
        pd.testing.assert_frame_equal(serial[name], results[name])


def test_lost_scheduler_is_one_error_with_the_resume_hint(tmp_path: Path) -> None:
    import distributed
    store = _store(tmp_path)
    local = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                     dashboard_address=":0")

    def close_after_first_part() -> None:
        deadline = time.monotonic() + 60
        while not list((tmp_path / "o" / "parts").glob("*.parquet")):
            if time.monotonic() > deadline:
                break
            time.sleep(0.02)
        local.close()

    closer = threading.Thread(target=close_after_first_part)
    closer.start()
    try:
        with pytest.raises(GreenlocError) as info:
            run_tasks([ProbeTask(i, 0.3) for i in range(20)], store, shared=SHARED,
                      dask_scheduler=local.scheduler_address, progress=False)
    finally:
        closer.join(60)
        local.close()
    assert f"lost the Dask scheduler at {local.scheduler_address}" in str(info.value)
    assert RESUME_HINT in str(info.value) and "\n" not in str(info.value)
    saved = len(list((tmp_path / "o" / "parts").glob("*.parquet")))
    assert 1 <= saved < 20


@pytest.mark.parametrize("address", ["not a url", "tcp://:x", "tcp://host:99999",
                                     "http://host:8786", "tcp://host"])
def test_malformed_scheduler_address_is_one_line(tmp_path: Path, address: str) -> None:
    result = CliRunner().invoke(main, ["simulate", "--out", str(tmp_path / "x"), "--layouts",
                                       "1", "--plays", "1", "--aps", "5", "--cells", "10",
                                       "--dask-scheduler", address])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "malformed Dask scheduler address" in lines[0], result.output


def test_workers_with_another_greenloc_version_are_refused() -> None:
    class Workers:
        def run(self, fn: Any) -> dict[str, str]:
            return {"tcp://10.0.0.1:4000": fn(), "tcp://10.0.0.2:4000": "0.0.1"}

    with pytest.raises(GreenlocError, match=r"tcp://10.0.0.2:4000 has 0.0.1; install greenloc"):
        runner._check_versions(Workers())

    class Broken:
        def run(self, fn: Any) -> dict[str, str]:
            raise ModuleNotFoundError("No module named 'greenloc'")

    with pytest.raises(GreenlocError, match=r"cannot run greenloc.*No module named"):
        runner._check_versions(Broken())


# ----------------------------------------------------------------------- signals and leaks

LONG = ["--aps", "5", "--cells", "10", "--coverage", "0.5", "--policies", "greedy",
        "--layouts", "8", "--plays", "6000", "--steps", "100", "--workers", "2",
        "--no-progress"]
"""A study whose tasks take about 2 s each: long enough to interrupt mid-run."""


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def study_process(out: Path, env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
    """The long study in a subprocess of its own session, answering Ctrl-C as started
    from a terminal even when pytest ignores SIGINT (a background job of a shell without
    job control does: the study would inherit that, and a study started ignoring SIGINT
    rightly keeps ignoring it)."""
    return subprocess.Popen([sys.executable, "-m", "greenloc", "simulate", "--out", str(out),
                             *LONG], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _start_study(out: Path) -> tuple[subprocess.Popen[bytes], list[int]]:
    """The long study in a subprocess (own session), once a task has finished; and its
    child processes (the pool workers and multiprocessing's resource tracker)."""
    proc = study_process(out)
    deadline = time.monotonic() + 120
    while not list(out.glob("parts/*.parquet")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no task finished in 120 s"
        time.sleep(0.05)
    children = _children(proc.pid)
    assert len(children) >= 2, children  # two workers (and the resource tracker)
    return proc, children


def _threads(pid: int) -> list[str]:
    """One line per thread of ``pid``: its name, state, kernel wait channel and blocked
    signals (what a study that does not answer a signal was doing)."""
    lines = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("*")):
        try:
            status = dict(line.split(":\t", 1) for line in
                          (task / "status").read_text().splitlines() if ":\t" in line)
            wchan = (task / "wchan").read_text()
        except OSError:
            continue
        lines.append(f"{pid}/{task.name} {status.get('Name', '?')} {status.get('State', '?')} "
                     f"wchan={wchan} SigBlk={status.get('SigBlk', '?')}")
    return lines


def communicate(proc: subprocess.Popen[bytes], timeout_s: float) -> bytes:
    """The study's standard error once it has ended; if it has not within ``timeout_s``,
    fail with what each of its threads and its children's was doing."""
    try:
        return proc.communicate(timeout=timeout_s)[1]
    except subprocess.TimeoutExpired:
        report = [line for pid in [proc.pid, *_children(proc.pid)] for line in _threads(pid)]
        pytest.fail(f"the study did not end within {timeout_s} s; its threads:\n"
                    + "\n".join(report))


def _assert_gone(pids: list[int], within_s: float = 5.0) -> None:
    deadline = time.monotonic() + within_s
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in pids if _alive(p)], "worker processes outlived the study"


def _cleanup(proc: subprocess.Popen[bytes], children: list[int]) -> None:
    for pid in [proc.pid, *children]:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
    proc.wait(10)


linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                      reason="reads /proc")


@linux_only
def test_sigkill_of_the_main_process_leaves_no_worker(tmp_path: Path) -> None:
    proc, children = _start_study(tmp_path / "o")
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        _assert_gone(children)
    finally:
        _cleanup(proc, children)


@linux_only
def test_sigterm_shuts_down_cleanly_and_keeps_finished_parts(tmp_path: Path) -> None:
    out = tmp_path / "o"
    proc, children = _start_study(out)
    try:
        os.kill(proc.pid, signal.SIGTERM)
        stderr = communicate(proc, 10)
        assert proc.returncode == 130, stderr
        assert b"finished tasks are saved" in stderr
        assert list((out / "parts").glob("*.parquet"))
        _assert_gone(children)
    finally:
        _cleanup(proc, children)


@linux_only
def test_second_ctrl_c_exits_at_once(tmp_path: Path) -> None:
    proc, children = _start_study(tmp_path / "o")
    try:
        start = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)  # like a terminal: the whole process group
        time.sleep(0.2)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        stderr = communicate(proc, 10)
        assert time.monotonic() - start < 10
        assert proc.returncode in (130, -signal.SIGINT), stderr
        assert b"finished tasks are saved" in stderr or proc.returncode == -signal.SIGINT
        _assert_gone(children)
    finally:
        _cleanup(proc, children)


@linux_only
def test_ctrl_c_while_workers_start_prints_one_line(tmp_path: Path) -> None:
    """Workers start with SIGINT held back: no traceback of theirs, only the message."""
    proc = study_process(tmp_path / "o")
    children: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(children) < 2 and time.monotonic() < deadline and proc.poll() is None:
            children = _children(proc.pid)
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        stderr = communicate(proc, 10)
        assert proc.returncode == 130, stderr
        assert stderr.decode().strip().splitlines() == [
            "greenloc: interrupted; finished tasks are saved, run the same command again to "
            "resume"]
        _assert_gone(children)
    finally:
        _cleanup(proc, children)
