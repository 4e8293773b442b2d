"""Compiled CasADi functions cached on disk: C code generated once, compiled once per machine.

:func:`compile_function` compiles a CasADi ``Function`` to C and loads it with
``casadi.external``, keeping the shared object under the ``jit`` subfolder of
:func:`user_cache_dir`, keyed by a hash of the C source, compiler, flags, CasADi version and
platform; :func:`jit_or_vm` falls back to the virtual machine when :class:`JitError` is raised
(no compiler, failed build). How entries are written, checked and evicted: docs/codegen.md.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import casadi as ca

__all__ = [
    "compile_function", "cache_folder", "entry_key", "jit_or_vm", "JitError",
    "MAX_ENTRIES", "SUBDIR", "user_cache_dir", "ENV_VAR",
]

#: The environment variable that overrides the cache folder.
ENV_VAR = "OPTSAMPLE_CACHE"

#: The cache folder's subfolder for compiled functions.
SUBDIR = "jit"
#: Objects kept in the folder; beyond it the least recently used are removed.
MAX_ENTRIES = 200

_LOCK = threading.Lock()
_COMPILER_ID: dict[str, str] = {}


class JitError(RuntimeError):
    """No working C compiler, or the build of a generated function failed."""


def user_cache_dir() -> Path:
    """optsample's cache folder: ``$OPTSAMPLE_CACHE`` if set, else ``$XDG_CACHE_HOME/optsample``,
    else ``~/.cache/optsample`` (the XDG base-directory convention); never the current folder."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "optsample"


def cache_folder(path: str | os.PathLike | None = None) -> Path:
    """``path`` if given, else the ``jit`` subfolder of :func:`user_cache_dir`."""
    return Path(path) if path is not None else user_cache_dir() / SUBDIR


def jit_or_vm(name: str, args: list, outs: list, names_in: list[str], names_out: list[str],
              jit: bool | None) -> tuple[ca.Function, bool]:
    """``(function, compiled)``: the Function compiled to C (when ``jit`` is not False and a C
    compiler works), else CasADi's SX virtual machine. The compiled object comes from this
    module's disk cache when another process built the same function before. ``jit=True``
    raises :class:`JitError` when the build fails; None falls back to the virtual machine."""
    vm = ca.Function(name, args, outs, names_in, names_out)
    if jit is not False:
        try:
            return compile_function(vm, flags=("-O2",)), True
        except (JitError, RuntimeError, OSError):  # no compiler / failed build: the VM
            if jit:
                raise
    return vm, False


def _compiler() -> str:
    cc = os.environ.get("CC") or "gcc"
    path = shutil.which(cc)
    if path is None:
        raise JitError(f"no C compiler: {cc} is not on PATH")
    return path


def _compiler_id(cc: str) -> str:
    """The compiler's path and its ``--version`` line (asked once per process)."""
    if cc not in _COMPILER_ID:
        try:
            out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
            first = (out.stdout or out.stderr).splitlines()[:1]
        except (OSError, subprocess.SubprocessError) as exc:
            raise JitError(f"C compiler {cc} does not run: {exc}") from None
        _COMPILER_ID[cc] = f"{cc} {first[0] if first else ''}"
    return _COMPILER_ID[cc]


def _source(fn: ca.Function) -> str:
    """The C source of ``fn`` (CasADi's code generator, no header, no main)."""
    gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    gen.add(fn)
    return gen.dump()


def entry_key(source: str, flags: tuple[str, ...], compiler_id: str) -> str:
    """Hex sha256 of what a compiled object depends on: source, flags, compiler, CasADi, platform."""
    h = hashlib.sha256()
    for part in (source, "\0".join(flags), compiler_id, ca.__version__, platform.machine(),
                 platform.system()):
        h.update(part.encode("utf-8"))
        h.update(b"\1")
    return h.hexdigest()


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _build(source: str, name: str, flags: tuple[str, ...], cc: str, folder: Path) -> Path:
    """Compile ``source`` into ``folder / (name + '.so')``; JitError with the compiler's words."""
    src = folder / f"{name}.c"
    src.write_text(source, encoding="utf-8")
    out = folder / f"{name}.so"
    cmd = [cc, *flags, "-fPIC", "-shared", str(src), "-o", str(out), "-lm"]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.SubprocessError) as exc:
        raise JitError(f"compiling {name}: {exc}") from None
    if res.returncode != 0 or not out.exists():
        msg = (res.stderr or res.stdout).strip().splitlines()
        raise JitError(f"compiling {name} failed ({cc}): {msg[0] if msg else res.returncode}")
    return out


def _load(name: str, so: Path, names_in, names_out) -> ca.Function:
    fn = ca.external(name, str(so))
    if list(fn.name_in()) != list(names_in) or list(fn.name_out()) != list(names_out):
        raise JitError(f"{so.name}: inputs/outputs {fn.name_in()} -> {fn.name_out()}, expected "
                       f"{list(names_in)} -> {list(names_out)}")
    return fn


def _prune(folder: Path, keep: int) -> None:
    """Remove the least recently used objects (and their checksums) beyond ``keep``."""
    try:
        entries = sorted(folder.glob("*.so"), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    for so in entries[keep:]:
        for p in (so, so.with_suffix(".sha256")):
            try:
                p.unlink()
            except OSError:
                pass


def compile_function(fn: ca.Function, *, flags=("-O2",), folder: str | os.PathLike | None = None,
                     max_entries: int = MAX_ENTRIES) -> ca.Function:
    """``fn`` compiled to C and loaded, from the disk cache when an intact entry is there.

    Parameters
    ----------
    fn : casadi.Function
        Any CasADi function that the code generator supports (SX or MX, maps included).
    flags : sequence of str
        Compiler flags (part of the key).
    folder : path, optional
        Cache folder (default :func:`cache_folder`).
    max_entries : int
        Objects kept in the folder (least recently used removed beyond it).

    Returns
    -------
    casadi.Function
        The external function: the same name, inputs and outputs as ``fn``.

    Raises
    ------
    JitError
        No working compiler, or the build failed.
    """
    name, source = fn.name(), _source(fn)
    names_in, names_out = list(fn.name_in()), list(fn.name_out())

    def load(so: Path) -> ca.Function:
        return _load(name, so, names_in, names_out)

    flags = tuple(str(f) for f in flags)
    cc = _compiler()
    key = entry_key(source, flags, _compiler_id(cc))
    base = cache_folder(folder)
    with _LOCK:
        try:
            base.mkdir(parents=True, exist_ok=True)
            writable = os.access(base, os.W_OK)
        except OSError:
            writable = False
        if not writable:
            with tempfile.TemporaryDirectory(prefix="optsample_jit_") as tmp:
                return load(_build(source, name, flags, cc, Path(tmp)))
        so = base / f"{name}-{key[:24]}.so"
        check = so.with_suffix(".sha256")
        if so.exists() and check.exists():
            try:
                intact = check.read_text(encoding="ascii").strip() == _sha256_file(so)
            except (OSError, UnicodeDecodeError):
                intact = False
            if intact:
                try:
                    loaded = load(so)
                except (RuntimeError, OSError, JitError):
                    pass  # not loadable after all: build it again below
                else:
                    try:
                        os.utime(so)  # recently used: pruned last
                    except OSError:
                        pass
                    return loaded
        with tempfile.TemporaryDirectory(prefix=".build_", dir=base) as tmp:
            built = _build(source, name, flags, cc, Path(tmp))
            digest = _sha256_file(built)
            tmp_check = Path(tmp) / "check"
            tmp_check.write_text(digest + "\n", encoding="ascii")
            os.replace(built, so)
            os.replace(tmp_check, check)
        _prune(base, max_entries)
        return load(so)
