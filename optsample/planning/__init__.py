"""Planning: where the formation goes next. Every planner has ``plan(ctx: PlanContext) ->
PlanDecision`` (:mod:`optsample.planning.protocol`).

``optsample.planning.astar`` is the function (6.8); its module is ``optsample.planning.astar`` in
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

__all__ = ["astar", "astar_world", "Path", "NoPathError", "LowPassReference", "GreedyDOptimal",
           "HorizonPlanner", "SourceSeeker", "AnemotaxisPlanner", "ChemotaxisPlanner", "Lawnmower",
           "Hold", "ExploreThenExploit"]
