"""The planner interface of the closed loop (Fig. 6.1): what a planner sees at one step
(:class:`PlanContext`), what it decides (:class:`PlanDecision`), and the :class:`Planner`
protocol every planner of :mod:`optsample.planning` follows. :mod:`optsample.mission` drives
planners through it; nothing here imports the loop."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from optsample.estimation import Estimate
    from optsample.robots import FleetState

__all__ = ["PlanContext", "PlanDecision", "Planner"]


@dataclass(frozen=True, eq=False)
class PlanContext:
    """What a planner sees at one planning step.

    Attributes
    ----------
    t : float, s, time of the step.
    step : int, index of the step (0-based).
    centre : (2,) virtual-centre reference position ``chi`` in m.
    heading : float, virtual-centre reference heading in rad.
    fleet : FleetState of the unicycles at ``t``.
    sensor_xy : (n_agents, 2) sensor positions in m at ``t``.
    q : (n, 3) all samples so far, rows ``[x, y, t]`` (m, m, s) — (3.10).
    y : (n,) measured concentrations of those samples.
    theta_hat : (p,) current estimate (the a-priori value before the first accepted fit) — (3.9).
    estimate : Estimate or None, the latest accepted fit.
    fim : (p, p) Fisher information (6.2) of the samples so far at ``theta_hat``, unscaled.
    wind_at_agents : (n_agents, 2) wind measured at the sensors, m/s.
    concentration_at_agents : (n_agents,) the latest measurements.
    region : the region (``Region``, ``OccupancyGrid`` or None).
    trusted : bool, the fit is trusted (see :class:`FitPolicy`).
    logdet_fim : float, log det of the FIM in scaled parameters (-inf if singular).
    wind_model : (2,) wind the model is fitted with, m/s.
    """

    t: float
    step: int
    centre: np.ndarray
    heading: float
    fleet: FleetState
    sensor_xy: np.ndarray
    q: np.ndarray
    y: np.ndarray
    theta_hat: np.ndarray
    estimate: Estimate | None
    fim: np.ndarray
    wind_at_agents: np.ndarray
    concentration_at_agents: np.ndarray
    region: Any = None
    trusted: bool = False
    logdet_fim: float = -math.inf
    wind_model: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True, eq=False)
class PlanDecision:
    """A planner's decision: the commanded virtual-centre velocity (m/s) and why.

    ``mode`` names the behaviour ("greedy", "horizon", "seek", "anemotaxis", "hold", ...),
    ``target`` an optional goal position (2,) in m, ``info`` anything worth logging (plain values).
    """

    velocity: np.ndarray
    mode: str = "hold"
    target: np.ndarray | None = None
    info: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """Maps a :class:`PlanContext` to a :class:`PlanDecision`."""

    name: str

    def plan(self, ctx: PlanContext) -> PlanDecision:
        ...

