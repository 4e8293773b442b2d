"""The disk cache of compiled CasADi functions (optsample.jitcache)."""

from __future__ import annotations

import shutil
import tempfile

import casadi as ca
import numpy as np
import pytest

from optsample import jitcache

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="no C compiler: gcc is not on PATH (shutil.which)")


def _function(name="jc_test", k=2.0):
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p")
    return ca.Function(name, [x, p], [ca.sin(x) * k + p * x, ca.sumsqr(x)], ["x", "p"], ["y", "n"])


def _eval(fn):
    y, n = fn(np.array([0.3, -1.2, 2.5]), 0.7)
    return np.asarray(y).ravel(), float(n)


def _count_builds(monkeypatch):
    calls = []
    real = jitcache._build

    def counting(*args, **kwargs):
        calls.append(args[1])
        return real(*args, **kwargs)

    monkeypatch.setattr(jitcache, "_build", counting)
    return calls


def test_second_build_reuses_the_object_and_equals_the_virtual_machine(tmp_path, monkeypatch):
    """Oracle: second method (CasADi's virtual machine on the same graph gives the same numbers,
    exactly here: a few libm calls) and a property (the second call compiles nothing: the build
    function is not called and the cached object's bytes are unchanged)."""
    calls = _count_builds(monkeypatch)
    vm = _function()
    first = jitcache.compile_function(vm, folder=tmp_path)
    assert calls == ["jc_test"]
    (so,) = tmp_path.glob("*.so")
    before = so.read_bytes()
    second = jitcache.compile_function(_function(), folder=tmp_path)
    assert calls == ["jc_test"]  # loaded, not compiled again
    assert so.read_bytes() == before
    for fn in (first, second):
        assert fn.name_in() == ["x", "p"] and fn.name_out() == ["y", "n"]
        y, n = _eval(fn)
        y_vm, n_vm = _eval(vm)
        np.testing.assert_allclose(y, y_vm, rtol=1e-15, atol=0)
        assert n == pytest.approx(n_vm, rel=1e-15)


def test_another_graph_is_another_entry(tmp_path, monkeypatch):
    """Oracle: property (the key hashes the generated source: a different constant in the graph
    gives a second object, and each loads its own numbers)."""
    calls = _count_builds(monkeypatch)
    a = jitcache.compile_function(_function(k=2.0), folder=tmp_path)
    b = jitcache.compile_function(_function(k=3.0), folder=tmp_path)
    assert len(calls) == 2 and len(list(tmp_path.glob("*.so"))) == 2
    assert not np.allclose(_eval(a)[0], _eval(b)[0])


@pytest.mark.parametrize("damage", ["truncate", "garbage", "checksum"])
def test_a_corrupted_entry_is_rebuilt(tmp_path, monkeypatch, damage):
    """Oracle: property (an entry whose object no longer matches its checksum, or whose checksum
    was altered, is compiled again, and the result equals the virtual machine's)."""
    jitcache.compile_function(_function(), folder=tmp_path)
    (so,) = tmp_path.glob("*.so")
    if damage == "truncate":
        so.write_bytes(so.read_bytes()[:100])
    elif damage == "garbage":
        so.write_bytes(b"not an object file" * 50)
    else:
        so.with_suffix(".sha256").write_text("0" * 64 + "\n")
    calls = _count_builds(monkeypatch)
    fn = jitcache.compile_function(_function(), folder=tmp_path)
    assert calls == ["jc_test"]
    np.testing.assert_allclose(_eval(fn)[0], _eval(_function())[0], rtol=1e-15)
    assert so.with_suffix(".sha256").read_text().strip() == jitcache._sha256_file(so)


def test_no_build_folder_is_left_behind(tmp_path, monkeypatch):
    """Oracle: property (the build folders are temporary: after a compile the cache holds only
    the object and its checksum, and the system's temporary folder gains no optsample_jit_*)."""
    sys_tmp = tmp_path / "systmp"
    sys_tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(sys_tmp))
    cache = tmp_path / "cache"
    jitcache.compile_function(_function(), folder=cache)
    assert sorted(p.suffix for p in cache.iterdir()) == [".sha256", ".so"]
    assert list(sys_tmp.iterdir()) == []


def test_least_recently_used_entries_are_pruned(tmp_path):
    """Oracle: property (with room for one entry, the second compile removes the first object and
    its checksum)."""
    jitcache.compile_function(_function("jc_a"), folder=tmp_path, max_entries=1)
    jitcache.compile_function(_function("jc_b"), folder=tmp_path, max_entries=1)
    names = sorted(p.name.split("-")[0] + p.suffix for p in tmp_path.iterdir())
    assert names == ["jc_b.sha256", "jc_b.so"]


def test_no_compiler_is_a_jit_error(tmp_path, monkeypatch):
    """Oracle: property (without a compiler the caller gets JitError, which jit_or_vm turns into
    its virtual-machine fallback)."""
    monkeypatch.setenv("CC", "no-such-compiler-optsample")
    with pytest.raises(jitcache.JitError, match="no C compiler"):
        jitcache.compile_function(_function(), folder=tmp_path)
    x = ca.SX.sym("x")
    fn, compiled = jitcache.jit_or_vm("jc_vm", [x], [2 * x], ["x"], ["y"], None)
    assert compiled is False and float(fn(3.0)) == 6.0
