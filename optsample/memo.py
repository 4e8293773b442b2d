"""One cache for whatever is built per object (a model's compiled kernels, a grid's tables).

:func:`per_object` memoises ``fn(obj, *key)`` in a table weakly keyed by ``obj``: the entries go
when ``obj`` goes, so a study that builds many models does not keep them alive, and two equal
objects share one entry (keys compare by ``==``, as in a dict). ``key`` holds the other,
hashable arguments. Thread-safe: a value is built at most once per key (a lock per table).
"""

from __future__ import annotations

import functools
import threading
import weakref
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["per_object"]

T = TypeVar("T")


def per_object(fn: Callable[..., T]) -> Callable[..., T]:
    """Decorate ``fn(obj, *key)`` so that its value is built once per ``(obj, key)`` and
    forgotten with ``obj``. ``obj`` must support weak references; ``key`` must be hashable.
    The decorated function has ``cache_clear()``."""
    table: weakref.WeakKeyDictionary[Any, dict[tuple, T]] = weakref.WeakKeyDictionary()
    lock = threading.RLock()

    @functools.wraps(fn)
    def cached(obj: Any, *key: Any) -> T:
        with lock:
            entries = table.setdefault(obj, {})
            if key not in entries:
                entries[key] = fn(obj, *key)
            return entries[key]

    def cache_clear() -> None:
        with lock:
            table.clear()

    cached.cache_clear = cache_clear  # type: ignore[attr-defined]
    return cached
