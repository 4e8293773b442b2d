"""Planning: where the formation goes next.

* :func:`astar` on an occupancy grid (6.8), with :class:`Path` and :class:`NoPathError`;
* :class:`LowPassReference` through waypoints (6.9)-(6.11);
* :class:`GreedyDOptimal`, gradient ascent on log det FIM (6.5)-(6.6);
* :class:`HorizonPlanner`, receding-horizon D-optimal control of the virtual centre as a unicycle;
* :class:`SourceSeeker` (A* to the estimated source, anemotaxis while log det FIM < J_min),
  :class:`AnemotaxisPlanner`, :class:`ChemotaxisPlanner`;
* :class:`Lawnmower`, :class:`Hold`, :class:`ExploreThenExploit` (baselines and search).

Every planner has ``plan(ctx: PlanContext) -> PlanDecision`` (:mod:`optsample.mission`). Note that
``optsample.planning.astar`` is the function; its module is ``optsample.planning.astar`` in
``sys.modules`` (``from optsample.planning.astar import grid_graph`` works as usual).
"""

from optsample.planning.anemotaxis import AnemotaxisPlanner
from optsample.planning.astar import NoPathError, Path, astar, astar_world
from optsample.planning.base import ExploreThenExploit, Hold, Lawnmower
from optsample.planning.chemotaxis import ChemotaxisPlanner
from optsample.planning.greedy import GreedyDOptimal
from optsample.planning.horizon import HorizonPlanner
from optsample.planning.reference import LowPassReference
from optsample.planning.seek import SourceSeeker

__all__ = [
    "astar",
    "astar_world",
    "Path",
    "NoPathError",
    "LowPassReference",
    "GreedyDOptimal",
    "HorizonPlanner",
    "SourceSeeker",
    "AnemotaxisPlanner",
    "ChemotaxisPlanner",
    "Lawnmower",
    "Hold",
    "ExploreThenExploit",
]
