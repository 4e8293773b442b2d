"""A* plain search's compiled engine: Dijkstra on an 8-connected grid, and its straightened path.

:func:`optsample.planning.astar.astar` falls back to plain Dijkstra where its heuristic is poor
(walls force long detours). That search ran in ``scipy.sparse.csgraph.dijkstra`` on the grid's
CSR matrix; :func:`dijkstra` runs it in C on the grid itself (``grid_dijkstra.c``, beside this
module), with a bucket queue and the neighbours computed from the occupancy: about 2x faster on
the bench's maze, 4x on an empty grid (docs/performance.md, "The compiled grid kernel"). It is
compiled once per machine into the JIT cache (:func:`optsample.jitcache.compile_source`) and
opened with ``ctypes``; without a working C compiler :func:`available` is False and A* keeps
scipy's engine.

The result is scipy's, not only the same cost: the distances are bit for bit those of
``scipy.sparse.csgraph.dijkstra`` on the same graph (both take the least ``dist[u] + w`` over a
node's neighbours, a value that does not depend on the queue), and each predecessor is the
neighbour scipy 1.17 settles first among those that give that value (the one of least distance,
of two at the same distance the larger node), chosen explicitly rather than by the order of
settling (``grid_dijkstra.c`` says why). tests/test_grid_kernel.py compares distances,
predecessors, paths and whole A* plans with scipy's engine.

Set the environment variable ``OPTSAMPLE_GRID_KERNEL=0`` to keep scipy's engine; A* also uses
scipy's inside :func:`optsample.fastpath.legacy_paths` (how the benchmark times both).
"""

from __future__ import annotations

import ctypes
import math
import os
import threading
from importlib import resources

import numpy as np

__all__ = ["available", "dijkstra", "walk", "NULL_IDX", "MAX_NODES"]

#: scipy's predecessor of a node that is not reached (and of the source).
NULL_IDX = -9999
#: Nodes indexed with int32 (as scipy does): larger grids are the caller's to search otherwise.
MAX_NODES = 2**31 - 2
_SQRT2 = math.sqrt(2.0)

_LOCK = threading.Lock()
_LIB: list = []  # [] not tried yet; [None] unavailable; [lib] loaded


def _open(path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    u8p = ctypes.POINTER(ctypes.c_uint8)
    dp = ctypes.POINTER(ctypes.c_double)
    i32p = ctypes.POINTER(ctypes.c_int32)
    i64p = ctypes.POINTER(ctypes.c_int64)
    i32, dbl = ctypes.c_int32, ctypes.c_double
    lib.osm_grid_dijkstra.argtypes = [u8p, i32, i32, i32, dbl, dbl, dp, i32p, i32p]
    lib.osm_grid_dijkstra.restype = ctypes.c_int64
    lib.osm_grid_walk.argtypes = [u8p, i32, i32, dbl, dp, i32p, i32, i32, i64p, ctypes.c_int64]
    lib.osm_grid_walk.restype = ctypes.c_int64
    return lib


def _lib():
    """The loaded kernel, or None (no compiler, build failed, or ``OPTSAMPLE_GRID_KERNEL=0``)."""
    if os.environ.get("OPTSAMPLE_GRID_KERNEL", "1").strip() == "0":
        return None
    if _LIB:
        return _LIB[0]
    with _LOCK:
        if not _LIB:
            from optsample.jitcache import JitError, compile_source

            source = resources.files("optsample.planning").joinpath("grid_dijkstra.c")
            try:
                lib = compile_source(source.read_text(encoding="utf-8"), "osm_grid_dijkstra",
                                      _open, flags=("-O2",))
            except (JitError, OSError, AttributeError):
                lib = None
            _LIB.append(lib)
    return _LIB[0]


def available() -> bool:
    """Whether the compiled engine is in use (compiled and loaded on the first call)."""
    return _lib() is not None


def _ptr(a: np.ndarray, ctype):
    return a.ctypes.data_as(ctypes.POINTER(ctype))


def _as_u8(blocked: np.ndarray) -> np.ndarray:
    b = np.ascontiguousarray(blocked)
    if b.dtype != np.bool_ and b.dtype != np.uint8:
        b = b.astype(bool)
    return b.view(np.uint8)


def dijkstra(blocked: np.ndarray, source: int, limit: float = math.inf):
    """Distances and predecessors from one cell, as ``scipy.sparse.csgraph.dijkstra`` gives them
    on :func:`optsample.planning.astar.grid_graph` (spacing 1) with ``limit`` and
    ``return_predecessors=True`` (module notes).

    Parameters
    ----------
    blocked : (ny, nx) bool array, True = wall.
    source : int, the node ``i * nx + j`` (a free cell).
    limit : float, grid steps; nodes farther are not settled.

    Returns
    -------
    dist : (ny nx,) float, grid steps, inf where not reached.
    pred : (ny nx,) int32, ``NULL_IDX`` at the source and where not reached.
    n_settled : int, the nodes with a finite distance.

    Raises
    ------
    RuntimeError
        The kernel is not available (:func:`available`).
    """
    lib = _lib()
    if lib is None:
        raise RuntimeError("the compiled grid kernel is not available")
    b = _as_u8(blocked)
    ny, nx = b.shape
    n = ny * nx
    if n > MAX_NODES:
        raise ValueError(f"dijkstra: a grid of {n} nodes, more than the kernel's {MAX_NODES}")
    dist = np.empty(n)
    pred = np.empty(n, dtype=np.int32)
    work = np.empty(4 * n, dtype=np.int32)
    n_settled = lib.osm_grid_dijkstra(_ptr(b, ctypes.c_uint8), ny, nx, int(source), float(limit),
                                      _SQRT2, _ptr(dist, ctypes.c_double),
                                      _ptr(pred, ctypes.c_int32), _ptr(work, ctypes.c_int32))
    return dist, pred, int(n_settled)


def walk(blocked: np.ndarray, dist: np.ndarray, pred: np.ndarray, s_idx: int,
         g_idx: int) -> np.ndarray:
    """The straightened path of :func:`optsample.planning.astar._straight_chain` with
    ``g = dist``, from ``s_idx`` to ``g_idx``, as (m,) int64 node indices.

    Parameters
    ----------
    blocked : (ny, nx) bool array.
    dist : (ny nx,) float, pred : (ny nx,) int32, a search from ``s_idx`` (:func:`dijkstra`, or
        scipy's) that reached ``g_idx``.

    Raises
    ------
    ValueError
        ``g_idx`` is not reached, or ``pred`` does not lead back to ``s_idx``.
    """
    lib = _lib()
    if lib is None:
        raise RuntimeError("the compiled grid kernel is not available")
    b = _as_u8(blocked)
    ny, nx = b.shape
    dist = np.ascontiguousarray(dist, dtype=float)
    pred = np.ascontiguousarray(pred, dtype=np.int32)
    if not math.isfinite(float(dist[g_idx])):
        raise ValueError(f"walk: goal node {g_idx} is not reached (distance inf)")
    cap = ny * nx
    chain = np.empty(cap, dtype=np.int64)
    m = lib.osm_grid_walk(_ptr(b, ctypes.c_uint8), ny, nx, _SQRT2, _ptr(dist, ctypes.c_double),
                          _ptr(pred, ctypes.c_int32), int(s_idx), int(g_idx),
                          _ptr(chain, ctypes.c_int64), cap)
    if m < 0:
        raise ValueError(f"walk: the predecessors do not lead from node {g_idx} back to {s_idx}")
    return chain[:m][::-1].copy()
