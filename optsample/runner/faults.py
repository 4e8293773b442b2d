"""A test-only hook: make chosen runs of a study raise (or hang), to test failure handling.

Set the environment variable ``OPTSAMPLE_INJECT_FAULT`` of the process that runs the study (the
one that calls :func:`~optsample.runner.map_runs`; it is read there, not in the workers)::

    OPTSAMPLE_INJECT_FAULT="raise:strategy=lawnmower"          # every lawnmower run raises
    OPTSAMPLE_INJECT_FAULT="raise:strategy=greedy,seed=1"      # the greedy runs of seed 1
    OPTSAMPLE_INJECT_FAULT="hang:seed=1"                       # runs of seed 1 sleep, then raise

``ACTION:FIELD=VALUE[,FIELD=VALUE...]``: a run matches when every named field of its key equals the
value (strings as they are, other values as compact JSON, e.g. ``start=[20.0,20.0]``). ``raise``
raises :class:`InjectedFault` instead of running it; ``hang`` sleeps :data:`HANG_S` seconds first
(a run that never finishes, for tests that kill a study mid-way), then raises. Unset, nothing
changes. Never set it outside tests.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

from optsample.errors import ConfigError, OptsampleError

__all__ = ["ENV_VAR", "HANG_S", "InjectedFault", "parse_fault", "fault_for", "apply_fault"]

ENV_VAR = "OPTSAMPLE_INJECT_FAULT"
#: How long a ``hang`` run sleeps before it raises (s).
HANG_S = 300.0
_ACTIONS = ("raise", "hang")


class InjectedFault(OptsampleError, RuntimeError):
    """The error an injected fault raises."""


def parse_fault(spec: str | None) -> tuple[str, dict[str, str]] | None:
    """``(action, {field: value})`` of a spec, or None when it is empty.

    Raises
    ------
    ConfigError
        For a spec that is not ``ACTION:FIELD=VALUE[,...]``.
    """
    if spec is None or not spec.strip():
        return None
    action, sep, rest = spec.strip().partition(":")
    if not sep or action not in _ACTIONS:
        raise ConfigError(f"{ENV_VAR} must be 'ACTION:FIELD=VALUE[,FIELD=VALUE...]' with ACTION in "
                          f"{list(_ACTIONS)}, got {spec!r}")
    match: dict[str, str] = {}
    # values may hold commas inside brackets ([20.0,20.0]): split only at depth 0
    depth, item, items = 0, "", []
    for ch in rest:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            items.append(item)
            item = ""
        else:
            item += ch
    items.append(item)
    for it in items:
        name, eq, value = it.partition("=")
        if not eq or not name.strip():
            raise ConfigError(f"{ENV_VAR}: {it!r} must be FIELD=VALUE, in {spec!r}")
        match[name.strip()] = value.strip()
    return action, match


def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))


def fault_for(key: dict, fault: tuple[str, dict[str, str]] | None) -> str | None:
    """The action for a run with this (plain JSON) key, or None."""
    if fault is None:
        return None
    action, match = fault
    if all(name in key and _text(key[name]) == value for name, value in match.items()):
        return action
    return None


def from_environment() -> tuple[str, dict[str, str]] | None:
    """The parsed value of :data:`ENV_VAR` (None when unset)."""
    return parse_fault(os.environ.get(ENV_VAR))


def apply_fault(action: str | None, key: dict) -> None:
    """Raise (after sleeping, for ``hang``) when ``action`` is set; nothing otherwise."""
    if action is None:
        return
    if action == "hang":
        time.sleep(HANG_S)
    raise InjectedFault(f"injected fault ({ENV_VAR}) in run {json.dumps(key, sort_keys=True)}")
