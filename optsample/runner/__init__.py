"""The study runner: where independent runs of a study execute and how they are recorded.

An experiment hands its tasks and a function that runs one to :func:`map_runs` and gets back the
records of the finished runs in task order (:class:`RunList`; failed runs in
:attr:`RunList.failed`). :mod:`~optsample.runner.executors` runs them (this process, a process
pool, Dask); :mod:`~optsample.runner.store` records each as it finishes so that a resumed study
rebuilds it instead of running it again. See ``docs/runner.md``.
"""

from optsample.runner.engine import RunList, map_runs
from optsample.runner.executors import EXECUTORS, dask_available, open_executor, resolve_scheduler
from optsample.runner.store import RunStore, config_hash, run_id, to_jsonable

__all__ = ["map_runs", "RunList", "RunStore", "config_hash", "run_id", "open_executor",
           "dask_available", "resolve_scheduler", "EXECUTORS", "to_jsonable"]
