"""``map_runs``: run a study's independent tasks, record each as it finishes, return the records.

See the package notes (:mod:`optsample.runner`) and ``docs/runner.md``.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import BrokenExecutor, CancelledError, as_completed
from typing import Any

import numpy as np

from optsample.errors import OptsampleError
from optsample.runner.executors import open_executor
from optsample.runner.store import RunStore, run_id, to_jsonable

#: What a run may fail with and still be recorded as a failed run while the study goes on: the
#: package's own errors (bad input met at run time, a solver's failure),
#: CasADi's (RuntimeError) and numerical ones (ValueError, ArithmeticError, numpy's LinAlgError).
#: Anything else (TypeError, AttributeError, KeyError, ...: a bug) stops the study, with the runs
#: finished so far kept in runs.jsonl for ``--resume``.
RUN_FAILURES = (OptsampleError, RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError)


def _lost_run_errors() -> tuple[type[BaseException], ...]:
    """What a future raises when the executor, not the run, failed (a worker process died)."""
    errors: list[type[BaseException]] = [BrokenExecutor, CancelledError]
    try:  # dask is optional
        from distributed import KilledWorker
    except ImportError:
        pass
    else:
        errors.append(KilledWorker)
    return tuple(errors)

__all__ = ["RunList", "RunFailed", "map_runs", "task_key"]

#: Task fields that are never part of a run's identity (the configuration itself, where a run
#: writes, objects handed over to save work).
_NOT_IDENTITY = frozenset({"cfg", "out", "truth"})


class RunFailed(OptsampleError, RuntimeError):
    """Some runs raised and there is no run store to record them. ``failures`` holds each failed
    run's ``{"id", "key", "error", "traceback"}``; the first traceback is attached as a note."""

    def __init__(self, message: str, failures: Sequence[dict] = ()) -> None:
        super().__init__(message)
        self.failures = list(failures)
        if self.failures and self.failures[0].get("traceback") and hasattr(self, "add_note"):
            self.add_note("first failed run's traceback:\n" + self.failures[0]["traceback"])


class RunList(list):
    """The records of the runs that finished, in the order of the tasks; :attr:`failed` lists the
    runs that raised, as ``{"id", "key", "error"}`` (their records are not in the list)."""

    def __init__(self, records: Iterable[Any] = (), failed: Sequence[dict] = ()) -> None:
        super().__init__(records)
        self.failed: list[dict] = list(failed)


def _plain(value: Any) -> bool:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return True
    if isinstance(value, (list, tuple)):
        return all(isinstance(v, (str, int, float, bool)) or v is None for v in value)
    try:
        import numpy as np

        return isinstance(value, np.generic)
    except ImportError:  # pragma: no cover
        return False


def task_key(fn: Callable, task: Any, key: Sequence[str] | Callable[[Any], dict] | None,
             index: int) -> dict:
    """The identity of a run: the function's name and the task's identifying fields.

    ``key`` names the fields (a sequence), or maps a task to its key dict (a callable); None takes
    every plain field (scalars and flat lists) of a dict task but ``cfg``, ``out`` and ``truth``,
    and the task itself (or its position, when it is not plain) otherwise.
    """
    head = {"fn": f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"}
    if callable(key):
        body = dict(key(task))
    elif key is not None:
        body = {k: task[k] for k in key}
    elif isinstance(task, dict):
        body = {k: v for k, v in task.items() if k not in _NOT_IDENTITY and _plain(v)}
    else:
        body = {"task": task} if _plain(task) else {"index": index}
    return to_jsonable({**head, **body})


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _execute(fn: Callable[[Any], Any], task: Any) -> dict:
    """Run one task where the executor put it; a failure of :data:`RUN_FAILURES` becomes a failed
    record, anything else (a bug) propagates."""
    t0 = time.perf_counter()
    try:
        record = fn(task)
    except RUN_FAILURES as exc:
        return {"ok": False, "error": _one_line(exc), "traceback": traceback.format_exc(),
                "wall_time_s": time.perf_counter() - t0}
    return {"ok": True, "record": record, "wall_time_s": time.perf_counter() - t0}


def map_runs(fn: Callable[[Any], Any], tasks: Iterable[Any], *, ctx: Any = None,
             key: Sequence[str] | Callable[[Any], dict] | None = None, workers: int = 1,
             progress: bool = False, desc: str = "runs", executor: str = "process",
             scheduler: str | None = None, store: RunStore | None = None) -> RunList:
    """``[fn(t) for t in tasks]`` on an executor, each run recorded as it finishes.

    Parameters
    ----------
    fn : callable
        A module-level function of one task (it must pickle); its return value is the run's record.
    tasks : iterable
        Picklable tasks (dicts in the experiments).
    ctx : RunContext, optional
        The study's context: its ``workers``, ``progress``, ``executor``, ``scheduler`` and
        ``store`` replace the arguments of the same names.
    key : sequence of str or callable, optional
        The task fields that identify a run in its study (see :func:`task_key`).
    workers, progress, desc, executor, scheduler, store
        As in :class:`~optsample.study.RunContext`; ``desc`` labels the progress bar. With a
        ``store`` (every study run by :func:`~optsample.study.run_study` has one), a run that
        raises is a failed run: recorded, listed in :attr:`RunList.failed`, and the others go on.
        Without one (library use, tests), the other runs finish and then :class:`RunFailed` is
        raised, so that no failure passes unseen.

    Returns
    -------
    RunList
        The records of the finished runs in task order (reloaded from ``store`` for the runs it
        holds already), with ``.failed``.
    """
    if ctx is not None:
        workers = ctx.workers
        progress = ctx.progress
        executor = getattr(ctx, "executor", executor)
        scheduler = getattr(ctx, "scheduler", scheduler)
        store = getattr(ctx, "store", store)
    tasks = list(tasks)
    keys = [task_key(fn, t, key, i) for i, t in enumerate(tasks)]
    ids = [run_id(k) for k in keys]
    if len(set(ids)) != len(ids):
        dup = next(k for i, k in enumerate(keys) if ids.index(ids[i]) != i)
        raise OptsampleError(f"two tasks of {desc!r} have the same key {dup}: name more fields in key=")

    results: dict[int, Any] = {}
    failed: list[dict] = []
    pending = []
    for i, rid in enumerate(ids):  # the runs the store holds are reloaded, the others run
        if store is not None and store.finished(rid):
            results[i] = store.load(rid)
        else:
            pending.append(i)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=len(tasks) - len(pending), desc=desc,
                   file=sys.stderr, leave=False)

    def finish(i: int, out: dict) -> None:
        if out["ok"]:
            results[i] = out["record"]
            if store is not None:
                store.add_ok(ids[i], keys[i], out["record"], out["wall_time_s"])
        else:
            failed.append({"id": ids[i], "key": keys[i], "error": out["error"],
                           "traceback": out.get("traceback")})
            if store is not None:
                store.add_failed(ids[i], keys[i], out["error"], out.get("traceback"),
                                 out["wall_time_s"])
        if bar is not None:
            bar.update(1)

    try:
        _run_pending(fn, tasks, pending, finish, executor, workers, scheduler)
    finally:
        if bar is not None:
            bar.close()
    failed.sort(key=lambda f: ids.index(f["id"]))
    if store is None and failed:
        raise RunFailed(f"{len(failed)} of {len(tasks)} runs failed; the first: {failed[0]['error']}",
                        failed)
    return RunList((results[i] for i in range(len(tasks)) if i in results),
                   [{k: v for k, v in f.items() if k != "traceback"} for f in failed])


def _run_pending(fn, tasks: list, pending: list[int], finish: Callable[[int, dict], None],
                 executor: str, workers: int, scheduler: str | None) -> None:
    """Run ``fn`` on the tasks at the indices ``pending`` on the executor, handing each outcome
    (:func:`_execute`'s dict) to ``finish(index, outcome)`` as it ends; a run the executor lost
    (a worker died, ...) is a failed run."""
    with open_executor(executor, workers, scheduler=scheduler, n_tasks=len(pending)) as ex:
        if ex is None:
            for i in pending:
                finish(i, _execute(fn, tasks[i]))
        elif pending:
            futures = {ex.submit(_execute, fn, tasks[i]): i for i in pending}
            lost = _lost_run_errors()
            for fut in as_completed(futures):
                try:
                    out = fut.result()
                except lost as exc:
                    out = {"ok": False, "error": _one_line(exc), "traceback": None,
                           "wall_time_s": 0.0}
                finish(futures[fut], out)
