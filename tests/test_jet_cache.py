"""The canonical jets' cache key: a hash of the source of the code that computes them.

Each test names its oracle in its docstring.
"""

from __future__ import annotations

import importlib
import sys

import numpy as np
from _imports import optsample_imports

from optsample.world import jet
from optsample.world.cache import config_key, load_or_compute, source_version


def test_jet_version_is_the_hash_of_the_listed_sources():
    """Oracle: second computation: the jets' version is source_version of the listed modules,
    and those include the jet's own set-up and the flow and transport solvers."""
    assert jet.cache_version() == "jet-" + source_version(jet.NUMERICS_MODULES)
    assert {"optsample.world.jet", "optsample.world.flow",
            "optsample.world.transport"} <= set(jet.NUMERICS_MODULES)


def test_jet_numerics_modules_cover_every_optsample_import():
    """Oracle: closure property, read from the code with ``ast``: every optsample module the
    listed modules import (besides errors and the cache itself) is listed, so a solver change
    anywhere in that code changes the key."""
    listed = set(jet.NUMERICS_MODULES)
    exempt = {"optsample.errors", "optsample.world.cache", "optsample.world.room_field"}
    for name in jet.NUMERICS_MODULES:
        for imported in optsample_imports(name):
            assert imported in listed | exempt, f"{name} imports {imported}, not listed"


def test_changing_a_hashed_source_changes_the_jet_key(tmp_path, monkeypatch):
    """Oracle: property of the key: with a probe module standing in for the listed numerics,
    an edit of its source gives another cache_version and so another key for the same jet
    configuration, and a cached jet under the old key is not read (recomputed); the same source
    gives the same key."""
    probe = tmp_path / "jet_numerics_probe.py"
    probe.write_text("def solve(x):\n    return 2 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.import_module("jet_numerics_probe")
    monkeypatch.setattr(jet, "NUMERICS_MODULES", ("jet_numerics_probe",))
    cfg = jet.jet_config(0.5, 16.0, 0.5, 0.5)
    jet.cache_version.cache_clear()
    v1 = jet.cache_version()
    key1 = config_key("jet", cfg, v1)
    jet.cache_version.cache_clear()
    assert config_key("jet", cfg, jet.cache_version()) == key1
    probe.write_text("def solve(x):\n    return 3 * x\n")
    jet.cache_version.cache_clear()
    v2 = jet.cache_version()
    assert v2 != v1 and config_key("jet", cfg, v2) != key1
    calls = []

    def compute():
        calls.append(1)
        return {"c": np.full(2, float(len(calls)))}

    load_or_compute("jet", cfg, compute, version=v1, directory=tmp_path)
    _, hit = load_or_compute("jet", cfg, compute, version=v2, directory=tmp_path)
    assert not hit and len(calls) == 2
    jet.cache_version.cache_clear()  # back to the real modules' version for later tests
    monkeypatch.delitem(sys.modules, "jet_numerics_probe")
