"""The public planning API: ``optsample.planning.astar(occupancy, start, goal, *,
spacing=1.0)`` returning a path with integer ``cells`` (m, 2) and ``cost``."""

import numpy as np

import optsample.planning as planning


def test_astar_is_the_function_named_by_the_issue():
    """Oracle: hand count on a 5 x 5 grid with a wall in column 2 (rows 1-3): the shortest
    8-connected path from (0, 0) to (4, 4) that does not cut the wall's corner (0, 2) -> (1, 3)
    goes (0,0) (0,1) (0,2) (0,3), diagonally to (1,4), then down to (4,4): 6 straight steps and one
    diagonal, cost 6 + sqrt(2) (cutting the corner would give 4 + 2 sqrt(2)); twice that with
    spacing 2."""
    occ = np.zeros((5, 5), dtype=bool)
    occ[1:4, 2] = True
    path = planning.astar(occ, (0, 0), (4, 4))
    assert path.cells.dtype.kind == "i" and path.cells.shape[1] == 2
    assert tuple(path.cells[0]) == (0, 0) and tuple(path.cells[-1]) == (4, 4)
    assert abs(path.cost - (6 + np.sqrt(2))) < 1e-12
    assert abs(planning.astar(occ, (0, 0), (4, 4), spacing=2.0).cost - 2 * path.cost) < 1e-12
    assert not occ[tuple(path.cells.T)].any()
