"""Fault injection for the runner's tests: make chosen runs of a study raise, or hang.

The runner calls an experiment's task function (``problem1.run_one``, ...) once per run. The tests
replace that function with a :class:`Faulty` wrapper that raises :class:`InjectedFault` (or sleeps,
then raises) for the tasks whose fields match, and runs the function otherwise. The wrapper keeps
the function's ``__module__`` and ``__qualname__``, so a run keeps its identity (its key and id in
``runs.jsonl``) and a later resume without the fault finds it.

Where it reaches: the experiments look the task function up in their module when they run, so a
``monkeypatch.setattr(problem1, "run_one", Faulty(...))`` reaches every run made in this process,
which is every run of a study with ``--workers 1`` (the runner then calls the task function here).
It does not reach a process pool: the pool pickles the task function by its name, and a
monkeypatch made in the parent is not what a child imports. The tests therefore run the studies
they inject into with one worker. A study in a subprocess (:func:`command`, for a test that kills
it) installs the wrapper in that process before it starts.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from pathlib import Path

from optsample.errors import OptsampleError

#: How long a ``hang`` run sleeps before it raises (s): longer than any test waits.
HANG_S = 300.0


class InjectedFault(OptsampleError, RuntimeError):
    """The error an injected fault raises (an OptsampleError: a failed run, not a bug)."""


class Faulty:
    """``fn`` made to raise (``action="raise"``) or to sleep :data:`HANG_S` s and raise
    (``"hang"``) for the tasks (dicts) whose fields equal every item of ``match``."""

    def __init__(self, fn, action: str, match: dict) -> None:
        if action not in ("raise", "hang"):
            raise ValueError(f"action must be 'raise' or 'hang', got {action!r}")
        functools.update_wrapper(self, fn)
        self.fn, self.action, self.match = fn, action, dict(match)

    def __call__(self, task):
        if all(task.get(k) == v for k, v in self.match.items()):
            if self.action == "hang":
                time.sleep(HANG_S)
            raise InjectedFault(f"injected fault in run {json.dumps(self.match, sort_keys=True)}")
        return self.fn(task)


def inject(monkeypatch, module, name: str, action: str, **match) -> None:
    """Replace ``module.name`` by a :class:`Faulty` wrapper for the rest of the test."""
    monkeypatch.setattr(module, name, Faulty(getattr(module, name), action, match))


def command(module: str, name: str, action: str, match: dict, argv: list[str]) -> list[str]:
    """A ``python -c`` command line that runs ``optsample`` with ``argv`` in a new process, its
    ``module.name`` wrapped by :class:`Faulty` first."""
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"import importlib, _faults; m = importlib.import_module({module!r}); "
            f"setattr(m, {name!r}, _faults.Faulty(getattr(m, {name!r}), {action!r}, {match!r})); "
            f"from optsample.cli import main; sys.exit(main({argv!r}))")
    return [sys.executable, "-c", code]
