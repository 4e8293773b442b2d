"""Shared by the truth-leak tests: every value reachable from an object."""

from __future__ import annotations

import numpy as np

_LEAVES = (str, bytes, int, float, bool, type(None), np.ndarray, np.generic)


def reachable(obj, seen=None, path="planner"):
    """Yield ``(path, value)`` for ``obj`` and every value reachable from it through attributes
    (``__dict__`` or ``__slots__``), dict keys and values, and sequence items; each object once.
    A random generator is a leaf (its state holds no value of the problem)."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    yield path, obj
    if isinstance(obj, _LEAVES) or isinstance(obj, np.random.Generator):
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield f"{path}[{k!r}]/key", k
            yield from reachable(v, seen, f"{path}[{k!r}]")
        return
    if isinstance(obj, (list, tuple, set, frozenset)):
        for i, v in enumerate(obj):
            yield from reachable(v, seen, f"{path}[{i}]")
        return
    d = getattr(obj, "__dict__", None)
    if d is None and hasattr(obj, "__slots__"):
        d = {s: getattr(obj, s) for s in obj.__slots__ if hasattr(obj, s)}
    for k, v in (d or {}).items():
        yield from reachable(v, seen, f"{path}.{k}")
