"""The steps of the loop of Fig. 6.1 other than the fit, each a small function: sample
(:func:`take_sample`), plan (:func:`plan_step`), move the virtual centre inside the region
(:func:`move_centre`) and the fleet after it (:func:`move_fleet`), and the agents' dropouts
(:func:`check_dropouts`, :func:`drop_due`).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.belief import Sample
from optsample.planning.protocol import PlanContext, PlanDecision, Planner
from optsample.robots import CommunicationGraph, FleetState, FormationController
from optsample.robots.formation import extent
from optsample.world.field import Field, measure
from optsample.world.region import Region
from optsample.world.sensors import SensorBank

__all__ = ["region_contains", "take_sample", "plan_step", "move_centre", "move_fleet",
           "check_dropouts", "drop_due"]


def region_contains(region: Any, xy: np.ndarray) -> np.ndarray:
    """(n,) bool: points (n, 2) m lie in the region's free space. ``region`` is a ``Region``
    (``contains``), an ``OccupancyGrid`` (``is_free``), or None (everything is inside)."""
    pts = np.atleast_2d(np.asarray(xy, dtype=float))
    if region is None:
        return np.ones(len(pts), dtype=bool)
    if hasattr(region, "contains"):
        return np.asarray(region.contains(pts), dtype=bool)
    if hasattr(region, "is_free"):
        return np.asarray(region.is_free(pts), dtype=bool)
    raise ConfigError(f"region must be a Region, an OccupancyGrid or None, got {type(region).__name__}")


def take_sample(field: Field, xy: np.ndarray, t: float, noise_std: float,
                rng: np.random.Generator, *, sensors: SensorBank | None = None,
                agents: np.ndarray | None = None) -> Sample:
    """Step 1: every agent samples the truth at its sensor point ``xy`` (n_a, 2) m at time ``t``
    s and reads the wind there. Without ``sensors``: Gaussian noise of std ``noise_std`` (the only
    use of ``rng``). With ``sensors`` (a :class:`~optsample.world.sensors.SensorBank`): the truth
    goes through its sensor model, drawing from ``rng``, the lag's state kept per agent
    (``agents`` (n_a,) the original indices of the rows); ``noise_std`` is then not used here."""
    n = len(xy)
    w = np.asarray(field.wind(xy, t), dtype=float).reshape(n, 2)
    q = np.empty((n, 3))
    q[:, :2] = xy
    q[:, 2] = t
    if sensors is None:
        c = measure(field, xy, t, noise_std, rng)
        return Sample(q=q, y=c, wind=w)
    clean = np.asarray(field.concentration(np.atleast_2d(np.asarray(xy, dtype=float)), t),
                       dtype=float).reshape(-1)
    r = sensors.read(clean, rng, t, agents)
    return Sample(q=q, y=np.array(r.values), wind=w, dropped=np.array(r.dropped),
                  censored=np.array(r.censored), saturated=np.array(r.saturated),
                  outlier_injected=np.array(r.outlier),
                  agent=np.arange(n) if agents is None else np.asarray(agents, dtype=int).copy())


def plan_step(planner: Planner, ctx: PlanContext) -> tuple[PlanDecision, np.ndarray, float]:
    """Step 3: the planner's decision, its velocity (2,) m/s checked, and the seconds it took.
    A non-finite or misshaped velocity is a planner bug: RuntimeError (nothing to fly)."""
    tic = time.perf_counter()
    decision = planner.plan(ctx)
    seconds = time.perf_counter() - tic
    v_cmd = np.asarray(decision.velocity, dtype=float).reshape(-1)
    if v_cmd.shape != (2,) or not np.isfinite(v_cmd).all():
        raise RuntimeError(f"planner {planner.name!r} returned velocity {decision.velocity!r}")
    return decision, v_cmd, seconds


def move_centre(controller: FormationController, region: Any, chi: np.ndarray,
                chi_new: np.ndarray, heading: float) -> tuple[np.ndarray, bool]:
    """Step 4, the projection of Sec. 6.1: ``chi_new`` when the formation about it is inside the
    region, else the move along x only, then y only, else ``chi``. Returns (centre (2,) m,
    projected)."""
    if region is None:
        return chi_new, False
    rot = controller.formation.rotated_offsets(heading)  # positions(c) = c + rot
    box = getattr(region, "_box", None) if type(region) is Region else None
    if box is not None:
        lo_x, hi_x, lo_y, hi_y = extent(rot)
    for k in range(3):  # the move, along x only, along y only
        cand = chi_new if k == 0 else (np.array([chi_new[0], chi[1]]) if k == 1
                                       else np.array([chi[0], chi_new[1]]))
        if box is not None:
            # Region.contains's box test on the extreme points, bit for bit (docs/mission.md)
            cx, cy = float(cand[0]), float(cand[1])
            x0, x1, y0, y1 = cx + lo_x, cx + hi_x, cy + lo_y, cy + hi_y
            if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(y0)
                    and math.isfinite(y1)):
                region_contains(region, cand[None, :] + rot)  # its error message
            inside = x0 >= box[0] and x1 < box[2] and y0 >= box[1] and y1 < box[3]
        else:
            inside = region_contains(region, cand[None, :] + rot).all()
        if inside:
            return cand, bool(cand is not chi_new)
    return chi.copy(), True


def move_fleet(controller: FormationController, fleet: FleetState, chi: np.ndarray,
               v_applied: np.ndarray, heading: float, Ts: float, substeps: int):
    """Step 5: the consensus (4.1) + extended consensus (4.8) + feedback linearisation (5.6)
    controller moves the unicycles over ``Ts`` s in ``substeps`` control periods while the
    reference moves from ``chi`` at ``v_applied`` (2,) m/s. Returns (FleetState, PeriodInfo,
    saturated (n_a,) bool in any period)."""
    fleet, info = controller.advance(fleet, chi, v_applied, heading, Ts / substeps, substeps)
    return fleet, info, info.saturated


def check_dropouts(dropouts, graph: CommunicationGraph, *, name: str = "dropouts"
                   ) -> list[tuple[int, float]]:
    """The dropouts ``[(agent, t_s), ...]`` (indices of the starting fleet) sorted by time.

    Raises ConfigError, naming ``name``, on a malformed entry or when after a drop some remaining
    agent has no directed path from a leader, which the consensus (4.1) needs (docs/mission.md).
    """
    if dropouts is None:
        return []
    n = graph.n_agents
    if isinstance(dropouts, (str, bytes)) or not hasattr(dropouts, "__iter__"):
        raise ConfigError(f"{name} must be a list of [agent, t_s] pairs, got {dropouts!r}")
    out: list[tuple[int, float]] = []
    for i, d in enumerate(dropouts):
        try:
            agent, t_drop = d
        except (TypeError, ValueError):
            raise ConfigError(f"{name}[{i}] must be a pair [agent, t_s], got {d!r}") from None
        if not (isinstance(agent, int | np.integer) and not isinstance(agent, bool)
                and 0 <= agent < n):
            raise ConfigError(f"{name}[{i}]: agent must be an integer in [0, {n - 1}], got {agent!r}")
        if not (isinstance(t_drop, int | float | np.number) and not isinstance(t_drop, bool)
                and np.isfinite(t_drop)):
            raise ConfigError(f"{name}[{i}]: t_s must be a finite time in s, got {t_drop!r}")
        out.append((int(agent), float(t_drop)))
    agents = [a for a, _ in out]
    if len(set(agents)) != len(agents):
        raise ConfigError(f"{name}: each agent may drop out once, got agents {agents}")
    out.sort(key=lambda d: d[1])
    adj, lead = graph.adjacency, graph.leaders
    alive = np.arange(n)
    for agent, t_drop in out:
        alive = alive[alive != agent]
        if alive.size == 0:
            raise ConfigError(f"{name}: agent {agent} at t = {t_drop:g} s would be the last to "
                              f"drop out; expected at least one agent to remain")
        left = CommunicationGraph(adj[np.ix_(alive, alive)], lead[alive])
        bad = left.unreachable()
        if bad.size:
            raise ConfigError(
                f"{name}: after agent {agent} drops out at t = {t_drop:g} s, agents "
                f"{alive[bad].tolist()} have no directed path from a leader (leaders left: "
                f"{alive[left.leaders].tolist()}); expected the remaining graph to keep a spanning "
                f"tree rooted at a leader, so that the formation can carry on")
    return out


def drop_due(dropouts: list[tuple[int, float]], t: float, agents: np.ndarray,
             controller: FormationController, fleet: FleetState
             ) -> tuple[list[int], FormationController, FleetState, np.ndarray]:
    """The agents whose dropout time has come at ``t`` leave (``controller.drop_agent``); the
    rest keep their offsets, gains and estimates. ``agents`` (n_a,) are the original indices of
    the fleet's rows. Returns (dropped agents, controller, fleet, agents); ``dropouts`` loses the
    applied entries."""
    dropped = []
    while dropouts and dropouts[0][1] <= t:
        agent, _ = dropouts.pop(0)
        row = int(np.flatnonzero(agents == agent)[0])
        controller, fleet = controller.drop_agent(fleet, row)
        agents = np.delete(agents, row)
        dropped.append(agent)
    return dropped, controller, fleet, agents
