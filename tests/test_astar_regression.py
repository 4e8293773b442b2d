"""A*'s output pinned on fixed pairs of fixed maps: the cost exactly, the path where it is pinned.

Oracle: the output of an earlier implementation (a second method, kept as data):
``tests/data/astar_reference_paths.json`` holds, for 75 pairs on five maps, whether a path was
found, its cost, its number of cells and (where pinned) a SHA-256 digest of its cells and cost.
It was written by the compiled A* of December 2026 (reduced-cost Dijkstra tries, landmark bounds)
with ``python tests/test_astar_regression.py --write``. The present search (Dijkstra from the start,
then the same straightening walk) picks another path of exactly the same cost on three pairs,
'speckle 0,82 -> 35,129', 'split 0,0 -> 59,129' and 'split 51,60 -> 39,100' (where several
shortest paths tie): their digest was removed, and for them the path's validity is checked
instead. Its ``n_expanded`` (A*'s closed set, counted without the old search's 0.1 % scaled
heuristic) is no longer pinned. Regenerate only for a change that is meant to change costs or
paths, and say so.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from optsample.bench.problem2_astar import bench_grid
from optsample.planning.astar import astar

DATA = Path(__file__).parent / "data" / "astar_reference_paths.json"


def _maps() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(11)
    split = np.zeros((60, 130), dtype=bool)
    split[:, 65] = True
    split[40:42, 65] = False
    return {
        "maze160": bench_grid(160, seed=3),
        "maze200": bench_grid(200, seed=4),
        "open120": np.zeros((120, 120), dtype=bool),
        "speckle": rng.random((100, 140)) < 0.3,
        "split": split,
    }


def _cases():
    """``(map name, start, goal)``: the far corners and 14 seeded random pairs per map."""
    out = []
    for name, occ in _maps().items():
        free = np.argwhere(~occ)
        rng = np.random.default_rng(len(name) * 7 + occ.shape[0])
        pairs = [(tuple(int(v) for v in free[0]), tuple(int(v) for v in free[-1]))]
        for _ in range(14):
            i, j = rng.choice(len(free), 2, replace=False)
            pairs.append((tuple(int(v) for v in free[i]), tuple(int(v) for v in free[j])))
        out += [(name, s, g) for s, g in pairs]
    return out


def _record(path) -> dict:
    cells = np.ascontiguousarray(path.cells, dtype=np.int64)
    digest = hashlib.sha256(cells.tobytes() + repr(float(path.cost)).encode()).hexdigest()
    return {"found": bool(path.found), "cost": float(path.cost), "n_cells": int(len(cells)),
            "sha256": digest}


def _key(name, s, g) -> str:
    return f"{name} {s[0]},{s[1]} -> {g[0]},{g[1]}"


def _valid(occ: np.ndarray, cells: np.ndarray) -> bool:
    """Consecutive cells are free 8-neighbours and a diagonal step has both corner cells free."""
    steps = np.diff(cells, axis=0)
    corners_free = [not (occ[a[0], b[1]] or occ[b[0], a[1]]) for a, b in zip(cells[:-1], cells[1:])]
    return (bool(np.all(np.max(np.abs(steps), axis=1) == 1)) and not occ[cells[:, 0], cells[:, 1]].any()
            and all(corners_free))


def test_astar_output_equals_the_recorded_one():
    """Oracle: second method, the earlier implementation's recorded output (module notes): on 75
    pairs of five maps (mazes, an open grid, a speckled one, a split room) the same ``found``,
    the same cost bit for bit and the same number of cells; the same cells (digest) where pinned,
    else a valid path from start to goal whose length re-summed from its steps is the cost (rel
    1e-12: the rounding of a sum of a few hundred steps)."""
    ref = json.loads(DATA.read_text())
    maps = _maps()
    cases = _cases()
    assert len(ref) == len(cases)
    n_pinned = 0
    for name, s, g in cases:
        path = astar(maps[name], s, g)
        got, want = _record(path), ref[_key(name, s, g)]
        assert (got["found"], got["cost"], got["n_cells"]) == (
            want["found"], want["cost"], want["n_cells"]), _key(name, s, g)
        if "sha256" in want:
            n_pinned += 1
            assert got["sha256"] == want["sha256"], _key(name, s, g)
        else:
            c = path.cells
            assert tuple(c[0]) == s and tuple(c[-1]) == g and _valid(maps[name], c)
            n_diag = int(np.count_nonzero(np.all(np.diff(c, axis=0) != 0, axis=1)))
            length = len(c) - 1 - n_diag + math.sqrt(2.0) * n_diag
            assert length == pytest.approx(path.cost, rel=1e-12)
    assert n_pinned == 72


if __name__ == "__main__" and "--write" in sys.argv:  # regenerate (module notes)
    maps = _maps()
    rec = {_key(n, s, g): _record(astar(maps[n], s, g)) for n, s, g in _cases()}
    DATA.parent.mkdir(exist_ok=True)
    DATA.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(rec)} cases to {DATA}")
elif __name__ == "__main__":
    pytest.main([__file__, "-q"])
