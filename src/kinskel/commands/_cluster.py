"""The tasks of ``kinskel batch`` on a Dask cluster (``dask.distributed``, the ``kinskel[dask]`` extra).

The client sends each worker a task of paths and parameters, never arrays: the worker reads its input
and writes its result folder itself, so the inputs and OUTDIR must be on a file system every worker
sees (as on HPC clusters). A worker that dies mid-task (killed, out of memory) loses only that task:
the scheduler runs it again on another worker, up to its ``distributed.scheduler.allowed-failures``
times, then reports it as a failure (``KilledWorker``), which becomes a failed row. No more tasks are
in flight than the cluster has worker threads, so a dying worker counts against the task that killed
it, not against tasks waiting behind it.
"""

from __future__ import annotations

import asyncio
import importlib.util
import logging
import os
import signal
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass

from ..errors import InputError
from ._common import one_line

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
"""Thread pools a worker process would otherwise size to the whole machine (Dask's nanny sets the
first three to 1 unless told)."""
WORKER_DIED = "the worker process died (killed, or out of memory) while extracting it"
INSTALL_HINT = "pip install 'kinskel[dask]'"


def dask_missing() -> bool:
    """Whether ``dask.distributed`` cannot be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return True
    return False


@dataclass(frozen=True)
class Cluster:
    """A connected client and what to tell the user about where it runs."""

    client: object
    description: str
    workers: int
    dashboard: str | None
    local: bool


def dask_setup(worker) -> None:
    """Preload of the local cluster's worker processes: they ignore SIGINT. A Ctrl-C in a terminal
    reaches every process of the batch's group; the batch cancels the tasks and closes the workers
    itself, rather than each worker dying with a traceback of its own."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_environment(jobs: int) -> dict:
    """The thread-pool sizes of ``jobs`` worker processes on this machine: each gets its share of the
    CPU cores, unless the user set a size (then that one)."""
    threads = str(max(1, (os.cpu_count() or 1) // jobs))
    return {name: os.environ.get(name) or threads for name in THREAD_VARIABLES}


@contextmanager
def connect(scheduler: str | None, jobs: int, retries: int, timeout: float):
    """Yield a :class:`Cluster`: the one at ``scheduler`` (an address), else a new local cluster of
    ``jobs`` worker processes of one thread each, closed on exit (its workers with it).

    A scheduler that cannot be reached in ``timeout`` seconds is an :class:`InputError`.
    """
    import dask
    from distributed import Client, LocalCluster

    # The scheduler's and workers' own log lines (a worker restarted, a task retried) are not the
    # batch's report: the rows and the one-line errors are.
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name.startswith("distributed"):  # Dask's configuration sets some of them one by one
            logging.getLogger(name).setLevel(logging.CRITICAL)
    if scheduler:
        client = _join(scheduler, timeout)
        try:
            yield _describe(client, f"the Dask cluster at {scheduler}", local=False)
        finally:
            client.close()
        return
    with dask.config.set({"distributed.scheduler.allowed-failures": retries}):
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address="127.0.0.1:0",
                               silence_logs=logging.CRITICAL, env=worker_environment(jobs),
                               preload=[__name__])
    try:
        with Client(cluster, set_as_default=False) as client:
            yield _describe(client, f"a local Dask cluster of {jobs} worker processes", local=True)
    finally:
        cluster.close()


def _join(scheduler: str, timeout: float):
    from distributed import Client
    from distributed.comm import resolve_address

    try:
        resolve_address(scheduler)  # a malformed address: Client would fail in a worse way
        return Client(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, ValueError, TimeoutError) as exc:
        raise InputError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({one_line(exc)})") \
            from None


def _describe(client, where: str, local: bool) -> Cluster:
    info = client.scheduler_info()
    workers = len(info.get("workers", {}))
    dashboard = client.dashboard_link if "dashboard" in info.get("services", {}) else None
    if dashboard and not _scheduler_has_bokeh(client):
        dashboard = None  # its pages would only say to install bokeh
    where += "" if local else f" ({workers} worker{'s' * (workers != 1)} now)"
    return Cluster(client, where, workers, dashboard, local)


def _scheduler_has_bokeh(client) -> bool:
    try:
        return bool(client.run_on_scheduler(lambda: importlib.util.find_spec("bokeh") is not None))
    except Exception:  # noqa: BLE001 - a scheduler that forbids run_on_scheduler: say what it says
        return True


def notes(cluster: Cluster, retries: int) -> list[str]:
    """What the user of a cluster joined with --scheduler should know before the batch waits on it."""
    if cluster.local:
        return []
    lines = [] if cluster.workers else ["batch: the cluster has no workers yet: the inputs wait for some"]
    try:
        allowed = cluster.client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures)
    except Exception:  # noqa: BLE001 - a scheduler that forbids run_on_scheduler: only a note is lost
        allowed = retries
    if allowed != retries:
        lines.append(f"batch: this scheduler runs an input again {allowed} times after its worker died "
                     f"(its distributed.scheduler.allowed-failures), not --retries {retries}")
    return lines


def run_on_cluster(client, tasks: list[dict], worker):
    """Yield the row of every task as it finishes: ``worker(task)`` (a module-level function) run on
    the cluster, with the task's paths made absolute for workers that run elsewhere. A task the cluster
    could not finish is a failed row naming the cause. Closing the generator (Ctrl-C, an error) cancels
    the tasks not yet finished.

    No more tasks are submitted than the cluster has threads: the scheduler would otherwise queue
    some on a worker behind the running one, and a worker that dies counts against every task it
    holds (toward ``KilledWorker``), not only against the one that killed it.
    """
    from distributed import as_completed

    pending, running = deque(tasks), {}
    finished = as_completed(loop=client.loop)
    threads = _Threads(client)
    try:
        while pending and len(running) < threads():
            _submit(client, worker, pending.popleft(), running, finished)
        for future in finished:
            task = running.pop(future)
            row = {"input": task["input"], "output": task["output"]}
            try:
                row = {**future.result(), **row}
            except (Exception, asyncio.CancelledError) as exc:  # noqa: BLE001 - each is a row
                row.update(status="failed", error=f"{task['input']}: {_cause(client, exc)}")
            while pending and len(running) < threads():
                _submit(client, worker, pending.popleft(), running, finished)
            yield row
    finally:
        client.cancel(list(running))


def _submit(client, worker, task: dict, running: dict, finished) -> None:
    future = client.submit(worker, _for_workers(task), pure=False)
    running[future] = task
    finished.add(future)


class _Threads:
    """The cluster's worker threads (at least 1), asked of the scheduler at most once a second: workers
    come and go (restarted, added by an adaptive cluster)."""

    def __init__(self, client):
        self.client, self.count, self.asked = client, 1, -float("inf")

    def __call__(self) -> int:
        if time.monotonic() - self.asked > 1.0:
            self.asked = time.monotonic()
            try:
                self.count = max(1, sum(self.client.nthreads().values()))
            except OSError:  # the scheduler is gone: the tasks in flight will say so
                pass
        return self.count


def _cause(client, exc: BaseException) -> str:
    """Why the cluster did not give a task's row: the error of the row."""
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        return f"{WORKER_DIED}, on each of {exc.allowed_failures + 1} tries"
    if client.status != "running" or isinstance(exc, OSError):
        return "the connection to the Dask scheduler was lost (a rerun does it)"
    if isinstance(exc, asyncio.CancelledError):
        return "the Dask scheduler cancelled the task"
    return f"the task failed on its worker: {type(exc).__name__}: {one_line(exc)}"


def _for_workers(task: dict) -> dict:
    options = dict(task["options"])
    if "mesh" in options:
        options["mesh"] = os.path.abspath(options["mesh"])
    return {**task, "input": os.path.abspath(task["input"]), "output": os.path.abspath(task["output"]),
            "options": options}
