"""Process-wide choice between the fast numerical paths and the former ones they replaced.

The fast paths (compiled global-start grid, compiled Fisher information, the fused controller
steps of a sampling period) compute the same quantities as the former code, up to the order of
floating-point operations; the former code is kept so that ``optsample bench`` can time both on
the same mission in one process and tests can compare them. Everything uses the fast paths unless
inside :func:`legacy_paths`. Functions with an explicit switch (``compiled=``, ``fast=``) take
``None`` to mean "the process-wide choice".
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["fast", "legacy_paths", "resolve"]

_LEGACY = [False]


def fast() -> bool:
    """True unless inside :func:`legacy_paths`."""
    return not _LEGACY[-1]


def resolve(flag: bool | None) -> bool:
    """``flag`` when given, else :func:`fast`."""
    return fast() if flag is None else bool(flag)


@contextmanager
def legacy_paths(enabled: bool = True) -> Iterator[None]:
    """Within the block, the former (slower) code paths are used (``enabled=False``: the fast
    ones). Nestable; restored on exit."""
    _LEGACY.append(bool(enabled))
    try:
        yield
    finally:
        _LEGACY.pop()
