"""When a CasADi solve counts as converged: one rule for every solver call in optsample.

A solve has converged when CasADi reports ``success`` (for ``sqpmethod`` also the return status
``"Solve_Succeeded"``) and the status is not one of Ipopt's lax stops, :data:`IPOPT_LAX_STOPS`
(``"Solved_To_Acceptable_Level"`` is treated as any unconverged stop). The status itself is
always kept (``Estimate.message``, ``HorizonSolution.status``, ``MissionLog.plan_status``). Why:
docs/solver-notes.md.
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
