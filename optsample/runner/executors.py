"""Where a study's runs execute: this process, a process pool, or a ``dask.distributed`` cluster.

:func:`open_executor` yields ``None`` (run the tasks here, one after the other) or an object with
the ``concurrent.futures.Executor`` ``submit`` method (``process``: a process pool of ``workers``;
``dask``: ``Client.get_executor(pure=False)`` on a ``LocalCluster`` configured by
:data:`LOCAL_WORKER_CONFIG`, or on the scheduler given by ``--scheduler`` or
:data:`SCHEDULER_ENV`), and shuts it down afterwards. dask is optional; asking for it without it is
a ConfigError. Runs draw from their own seeds, so records do not depend on the executor
(``docs/runner.md``, "Executors").
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from optsample.errors import ConfigError, OptsampleError

__all__ = ["EXECUTORS", "SCHEDULER_ENV", "dask_available", "resolve_scheduler", "open_executor"]

#: The executors ``optsample run --executor`` accepts.
EXECUTORS = ("process", "dask")
#: Environment variable with the address of an existing Dask scheduler (``tcp://HOST:PORT``).
SCHEDULER_ENV = "OPTSAMPLE_DASK_SCHEDULER"
#: Seconds to wait for a remote scheduler to answer, and for its first worker.
CONNECT_TIMEOUT_S = 30.0

_DASK_HINT = "pip install 'optsample[dask]'"

#: Dask settings for the workers of the local cluster: no statistical profiler and glibc's own
#: malloc tuning (both cost a mission CPU time: docs/runner.md, "A mission in a Dask worker").
LOCAL_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_scheduler(scheduler: str | None) -> str | None:
    """The scheduler address to use: ``scheduler``, else :data:`SCHEDULER_ENV`, else None."""
    value = scheduler if scheduler else os.environ.get(SCHEDULER_ENV) or None
    if value is not None and "://" not in value and ":" not in value:
        raise ConfigError(f"--scheduler must be an address like tcp://HOST:8786, got {value!r}")
    return value


def check_executor(kind: str) -> None:
    """Raise ConfigError for an unknown executor, or for ``dask`` without dask installed."""
    if kind not in EXECUTORS:
        raise ConfigError(f"--executor must be one of {list(EXECUTORS)}, got {kind!r}")
    if kind == "dask" and not dask_available():
        raise ConfigError(f"--executor dask needs dask.distributed, which is not installed ({_DASK_HINT})")


@contextlib.contextmanager
def open_executor(kind: str = "process", workers: int = 1, *, scheduler: str | None = None,
                  n_tasks: int | None = None) -> Iterator[Any]:
    """Yield ``None`` (run here) or an executor with ``submit``; see the module docstring.

    Parameters
    ----------
    kind : {"process", "dask"}
    workers : int
        Worker processes (a local pool or LocalCluster); ignored with a remote ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``dask`` only).
    n_tasks : int, optional
        How many tasks will be submitted: a local pool never starts more workers than tasks.
    """
    check_executor(kind)
    workers = max(1, int(workers))
    if n_tasks is not None:
        workers = max(1, min(workers, int(n_tasks)))
    if kind == "process":
        if scheduler:
            raise ConfigError("--scheduler needs --executor dask")
        if workers <= 1:
            yield None
            return
        pool = ProcessPoolExecutor(max_workers=workers)
        finished = False
        try:
            yield pool
            finished = True
        finally:
            # an interrupted study (an error, Ctrl-C) does not wait for the queued runs
            pool.shutdown(wait=finished, cancel_futures=not finished)
        return
    with _dask_client(workers, scheduler) as client:
        ex = client.get_executor(pure=False)
        finished = False
        try:
            yield ex
            finished = True
        finally:
            ex.shutdown(wait=finished)


@contextlib.contextmanager
def _dask_client(workers: int, scheduler: str | None) -> Iterator[Any]:
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S:g}s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--scheduler {scheduler!r}: no Dask scheduler answered "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
                              ) from None
        try:
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except (TimeoutError, OSError):
                raise OptsampleError(f"the Dask scheduler {scheduler} has no worker after "
                                     f"{CONNECT_TIMEOUT_S:g} s (start one: dask worker {scheduler})"
                                     ) from None
            yield client
        finally:
            client.close()
        return
    import dask

    with dask.config.set(LOCAL_WORKER_CONFIG):  # read when the nannies start their workers
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
