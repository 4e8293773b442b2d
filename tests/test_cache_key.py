"""The room cache's key: the resolved room and a numerics version derived from the solver code.

Each test names its oracle in its docstring.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from _imports import optsample_imports

from optsample.errors import ConfigError
from optsample.world import rooms
from optsample.world.cache import load_or_compute, source_version


def _import_module_from(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_source_version_follows_the_source(tmp_path, monkeypatch):
    """Oracle: property of a hash of the source: an edit of a listed module's file changes the
    version; the same text with CRLF line endings does not; a library version is part of it."""
    path = tmp_path / "numerics_probe.py"
    path.write_text("def solve(x):\n    return 2 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    _import_module_from(path, "numerics_probe")
    v1 = source_version(["numerics_probe"])
    assert v1 == source_version(["numerics_probe"]) and len(v1) == 16
    path.write_bytes(b"def solve(x):\r\n    return 2 * x\r\n")
    assert source_version(["numerics_probe"]) == v1
    path.write_text("def solve(x):\n    return 3 * x\n")
    assert source_version(["numerics_probe"]) != v1
    assert source_version(["numerics_probe"], libraries=()) != source_version(["numerics_probe"])
    monkeypatch.delitem(sys.modules, "numerics_probe")


def test_source_version_refuses_unreadable_code():
    """Oracle: specification: a module without a readable .py source cannot give a version (a
    cache that cannot see its code must not be trusted)."""
    with pytest.raises(ConfigError, match="cannot read the source of module 'math'"):
        source_version(["math"])


def test_numerics_modules_cover_every_optsample_import_of_the_room_code():
    """Oracle: closure property, read from the code with ``ast``: every optsample module that the
    listed modules import (besides errors, the cache itself and the interpolating RoomField, which
    do not compute cached arrays) is listed, so a solver change anywhere in that code changes the
    key. A new module that the room code starts to import makes this test fail until listed."""
    listed = set(rooms.NUMERICS_MODULES)
    exempt = {"optsample.errors", "optsample.world.cache", "optsample.world.room_field"}
    for name in rooms.NUMERICS_MODULES:
        for imported in optsample_imports(name):
            assert imported in listed | exempt, f"{name} imports {imported}, not listed"


def test_room_version_is_the_hash_of_the_listed_sources():
    """Oracle: second computation: the room cache's version equals source_version of the listed
    modules (so it changes with their source, which the test above guards)."""
    assert rooms.cache_version() == "room-" + source_version(rooms.NUMERICS_MODULES)


def test_a_new_numerics_version_recomputes(tmp_path):
    """Oracle: the cache contract: the same configuration under another numerics version is a
    miss (recomputed and stored beside the old file); under the old version it is still a hit."""
    calls = []

    def compute():
        calls.append(1)
        return {"x": np.arange(3.0) + len(calls)}

    a, hit_a = load_or_compute("t", {"a": 1}, compute, version="v1", directory=tmp_path)
    b, hit_b = load_or_compute("t", {"a": 1}, compute, version="v2", directory=tmp_path)
    c, hit_c = load_or_compute("t", {"a": 1}, compute, version="v1", directory=tmp_path)
    assert (hit_a, hit_b, hit_c, len(calls)) == (False, False, True, 2)
    np.testing.assert_array_equal(c["x"], a["x"])
    assert not np.array_equal(b["x"], a["x"])
