"""The compiled A*'s exact output (cells, cost, n_expanded) pinned on fixed pairs of fixed maps.

Oracle: the previous implementation's output (a second method, kept as data). Every optimisation
of ``optsample.planning.astar.astar`` so far was meant to leave its result unchanged bit for bit,
including which of several equal-cost paths it returns; ``tests/data/astar_reference_paths.json``
holds, for each case, the cost and expanded count and a SHA-256 digest of the path's cells and
cost. It was written by running this module as a script (``python tests/test_astar_regression.py
--write``) with the A* of the commit before the landmark-tree bound and the run-wise path walk
(the search of December 2026 with the triangle bounds of the landmarks); regenerate it only for a
change that is meant to change paths, and say so.
"""

from __future__ import annotations

import hashlib
import json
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
    return {"found": bool(path.found), "cost": float(path.cost), "n_expanded": int(path.n_expanded),
            "n_cells": int(len(cells)), "sha256": digest}


def _key(name, s, g) -> str:
    return f"{name} {s[0]},{s[1]} -> {g[0]},{g[1]}"


def test_astar_output_equals_the_recorded_one():
    """Oracle: second method, the previous implementation's recorded output (module notes): the
    same cells (digest), cost (exactly) and expanded count on 75 pairs of five maps (mazes, an
    open grid, a speckled one, a split room), including far pairs that take the plain-Dijkstra
    route with the landmarks' bounds."""
    ref = json.loads(DATA.read_text())
    maps = _maps()
    cases = _cases()
    assert len(ref) == len(cases)
    for name, s, g in cases:
        got = _record(astar(maps[name], s, g))
        want = ref[_key(name, s, g)]
        assert got == want, _key(name, s, g)


if __name__ == "__main__" and "--write" in sys.argv:  # regenerate (module notes)
    maps = _maps()
    rec = {_key(n, s, g): _record(astar(maps[n], s, g)) for n, s, g in _cases()}
    DATA.parent.mkdir(exist_ok=True)
    DATA.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(rec)} cases to {DATA}")
elif __name__ == "__main__":
    pytest.main([__file__, "-q"])
