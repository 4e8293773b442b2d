"""The study runner: where independent runs of a study execute and how they are recorded.

An experiment describes its runs as task dicts and hands them, with a function that runs one task,
to :func:`map_runs`; it gets back the records of the runs that finished, in the order of the tasks.
What happens in between is this package's business:

* :mod:`~optsample.runner.executors`: in this process, a process pool, or a ``dask.distributed``
  cluster (local or remote);
* :mod:`~optsample.runner.store`: every finished run is appended to ``DIR/runs.jsonl`` as soon as it
  finishes, its full record (MissionLog included) as data in ``DIR/runs/<id>.json`` and ``.npz``; a
  resumed study rebuilds those instead of running them again.

A run that raises is a *failed run*: its error is recorded, the other runs go on, and the caller
sees it in :attr:`RunList.failed` instead of in the list. See ``docs/runner.md``.
"""

from optsample.runner.engine import RunList, map_runs
from optsample.runner.executors import EXECUTORS, dask_available, open_executor, resolve_scheduler
from optsample.runner.store import RunStore, config_hash, run_id, to_jsonable

__all__ = ["map_runs", "RunList", "RunStore", "config_hash", "run_id", "open_executor",
           "dask_available", "resolve_scheduler", "EXECUTORS", "to_jsonable"]
