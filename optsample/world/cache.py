"""An on-disk cache of computed fields (``.npz``) keyed by a hash of their configuration and of the
code that computes them (:func:`source_version`), under :func:`optsample.jitcache.user_cache_dir`.

Writes are atomic (temporary name, then rename); an unreadable file, or one whose stored
configuration differs, is recomputed. See docs/world.md ("The field cache").
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from optsample.errors import ConfigError
from optsample.jitcache import ENV_VAR, user_cache_dir

__all__ = ["cache_dir", "config_key", "load_or_compute", "source_version", "ENV_VAR"]


def cache_dir(path: str | os.PathLike | None = None) -> Path:
    """The cache directory: ``path`` if given, else :func:`optsample.jitcache.user_cache_dir`."""
    return Path(path) if path is not None else user_cache_dir()


def _canonical(cfg: Mapping) -> str:
    def default(obj):
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, tuple):
            return list(obj)
        raise ConfigError(f"cache key: value of type {type(obj).__name__} is not plain data")

    # ints and floats of equal value hash alike (YAML may write 160 or 160.0)
    def norm(x):
        if isinstance(x, Mapping):
            return {str(k): norm(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [norm(v) for v in x]
        if isinstance(x, bool) or x is None or isinstance(x, str):
            return x
        if isinstance(x, (int, float, np.integer, np.floating)):
            return float(x)
        return x

    return json.dumps(norm(cfg), sort_keys=True, default=default, separators=(",", ":"))


def source_version(modules, *, libraries=("numpy", "scipy")) -> str:
    """A 16-hex-digit hash of the source files of ``modules`` (importable names, in order, line
    endings normalised) and of the ``libraries``' versions: any edit, a comment included, changes it.

    Raises ConfigError when a module's source cannot be read (no ``.py`` file): a cache that cannot
    see its code must not be trusted.
    """
    h = hashlib.sha256()
    for name in modules:
        mod = importlib.import_module(name)
        path = getattr(mod, "__file__", None)
        try:
            text = Path(path).read_bytes() if path and str(path).endswith(".py") else None
        except OSError:
            text = None
        if text is None:
            raise ConfigError(f"cache version: cannot read the source of module {name!r} "
                              f"(file {path!r}); expected a .py file")
        h.update(name.encode() + b"\0" + text.replace(b"\r\n", b"\n") + b"\0")
    for lib in libraries:
        h.update(f"{lib}={importlib.import_module(lib).__version__}\0".encode())
    return h.hexdigest()[:16]


def config_key(kind: str, cfg: Mapping, version: str) -> str:
    """A 20-hex-digit key of ``(kind, version, cfg)``; equal configurations give equal keys."""
    text = f"{kind}|{version}|{_canonical(cfg)}"
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]


def load_or_compute(
    kind: str,
    cfg: Mapping,
    compute: Callable[[], Mapping[str, np.ndarray]],
    *,
    version: str,
    directory: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> tuple[dict[str, np.ndarray], bool]:
    """Arrays of a computed field, from the cache if present, else from ``compute()`` (then stored).

    Parameters
    ----------
    kind : str
        What is cached (part of the file name, e.g. ``"room"``).
    cfg : mapping of plain data
        The configuration the arrays depend on (hashed into the key).
    compute : callable returning a mapping name -> array
    version : str
        The computing code's version, e.g. :func:`source_version` of its modules; a file stored
        under another version is ignored (and replaced).
    directory : path, optional
        See :func:`cache_dir`.
    use_cache : bool
        False computes without reading or writing the cache.

    Returns
    -------
    arrays : dict name -> array
    hit : bool
        True if the arrays came from the cache.
    """
    if not use_cache:
        return dict(compute()), False
    key = config_key(kind, cfg, version)
    folder = cache_dir(directory)
    path = folder / f"{kind}-{key}.npz"
    text = _canonical(cfg)
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                stored = str(data["__config__"])
                if stored == text and str(data["__version__"]) == version:
                    arrays = {k: data[k] for k in data.files if not k.startswith("__")}
                    return arrays, True
        except (OSError, ValueError, KeyError):
            pass  # unreadable or stale: recompute below
    arrays = dict(compute())
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{kind}-{key}-", suffix=".npz", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, __config__=np.array(text), __version__=np.array(version),
                                **arrays)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; other users of the folder may read it
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):  # only when the write failed: os.replace moved it otherwise
            os.unlink(tmp)
    return arrays, False
