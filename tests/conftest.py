"""Shared by every test module: one cache folder for the whole test session.

The package caches compiled C functions (``$OPTSAMPLE_CACHE/jit``, optsample.jitcache) and computed
rooms and jets in ``$OPTSAMPLE_CACHE``, else in the user's cache folder
(``optsample.jitcache.user_cache_dir``). When ``OPTSAMPLE_CACHE`` is not set, the session sets it to
a temporary folder that every test and every process it starts shares, and removes it at the end:
a test run then neither fills the user's cache nor compiles every C function again in each test
process (about 6 s for each of the fits' and the global start's kernels). Tests that need a cache
of their own still set it (monkeypatch) or pass a folder explicitly.
"""

from __future__ import annotations

import os
import shutil
import tempfile

_ENV = "OPTSAMPLE_CACHE"


def pytest_configure(config):
    if _ENV not in os.environ:
        folder = tempfile.mkdtemp(prefix="optsample_test_cache_")
        os.environ[_ENV] = folder
        config._optsample_session_cache = folder


def pytest_unconfigure(config):
    folder = getattr(config, "_optsample_session_cache", None)
    if folder is not None:
        os.environ.pop(_ENV, None)
        shutil.rmtree(folder, ignore_errors=True)
