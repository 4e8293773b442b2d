"""When a CasADi solve counts as converged: one rule for every solver call in optsample.

The rule: a solve has converged when CasADi reports ``success`` (or, for ``sqpmethod``, the return
status ``"Solve_Succeeded"``: casadi 3.8.2 can pass its KKT test yet leave the unified status
unknown after an eigenvalue convexification) **and** the status is not one of Ipopt's lax stops,
:data:`IPOPT_LAX_STOPS`. Ipopt's ``"Solved_To_Acceptable_Level"`` means it met only the loose
``acceptable_*`` tolerances (dual infeasibility up to 1e10 by default) for a few iterations; on the
3-D plume model it was seen at a cost 1e4 times the minimum. So it is treated exactly like any
other unconverged stop (an iteration limit): the estimator reports ``success=False``, the horizon
planner uses the plan only as a feasible improvement, else falls back. The status itself is
always kept (``Estimate.message``, ``HorizonSolution.status``, ``MissionLog.plan_status``), so a
study's ``results.json`` counts how often it happened.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["IPOPT_ACCEPTABLE", "IPOPT_LAX_STOPS", "converged"]

IPOPT_ACCEPTABLE = "Solved_To_Acceptable_Level"

#: Ipopt statuses that CasADi may flag ``success`` but that are not convergence.
IPOPT_LAX_STOPS = frozenset({IPOPT_ACCEPTABLE, "Feasible_Point_Found"})


def converged(stats: Mapping[str, Any]) -> bool:
    """True when a CasADi ``nlpsol`` call's ``stats()`` say it converged (the rule above)."""
    status = str(stats.get("return_status", ""))
    if status in IPOPT_LAX_STOPS:
        return False
    return bool(stats.get("success", False)) or status == "Solve_Succeeded"
