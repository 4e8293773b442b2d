"""The closed loop of Section 6.1, Fig. 6.1: sample, fit, plan, move, record.

A :class:`MissionRun` holds one mission (its settings, and its :class:`MissionState`) and takes one
sampling step per :meth:`~MissionRun.step`; :func:`mission` runs it to the end and returns the
frozen :class:`MissionLog`. Neither does file I/O or plotting. Step ``k`` (time
``t_k = t_start + k Ts``) is :meth:`~MissionRun.sense` then :meth:`~MissionRun.act`:

0. agents whose dropout time has come leave the fleet (:func:`drop_due`, checked in advance by
   :func:`check_dropouts`);
1. :func:`take_sample`: every agent samples the truth at its sensor point, with Gaussian noise or
   through a sensor model (:mod:`optsample.world.sensors`), and reads the wind there; the
   :class:`Belief` (:mod:`optsample.estimation.belief`) adds them and the Fisher information (6.2)
   of the readings that carry it;
2. :func:`fit_step`: on the schedule of :class:`FitPolicy` the leader fits the model to all
   samples so far (6.1), warm-started, and until the fit is *trusted* also from a global start
   (:func:`fit_once`). A solver's failure keeps the previous estimate and is logged;
3. :func:`plan_step`: the planner maps a :class:`PlanContext` to a :class:`PlanDecision`;
4. :func:`move_centre`: the virtual centre moves ``chi <- chi + Ts v``, projected so that the
   formation stays inside the region (the thesis keeps the previous position [18]; here each axis
   is tried alone first, so the formation slides along a wall instead of sticking);
5. :func:`move_fleet`: the consensus (4.1) + (4.8) + feedback linearisation (5.6) controller moves
   the unicycles over ``Ts`` towards the new reference;
6. the :class:`~optsample.recorder.MissionRecorder` records the step.

Planners follow the :class:`Planner` protocol (``name``, ``plan(ctx)``); a planner's ``reset()``,
if it has one, is called when a run is made. A planner reports a solver in its decision's ``info``
(keys ``solver_status``, ``n_iter``, ``fallback``, ``fallback_reason``); the log keeps them.
"""

from optsample.estimation.belief import Belief, Sample
from optsample.mission.fit import FitPolicy, fit_due, fit_once, fit_step
from optsample.mission.run import MissionRun, MissionState, mission
from optsample.mission.steps import (
    check_dropouts,
    drop_due,
    move_centre,
    move_fleet,
    plan_step,
    region_contains,
    take_sample,
)
from optsample.planning.protocol import PlanContext, PlanDecision, Planner
from optsample.recorder import FitRecord, MissionLog

__all__ = [
    "PlanContext", "PlanDecision", "Planner", "FitPolicy", "FitRecord", "MissionLog", "mission",
    "MissionRun", "MissionState", "region_contains", "Belief", "Sample", "take_sample", "fit_due",
    "fit_once", "fit_step", "plan_step", "move_centre", "move_fleet", "check_dropouts", "drop_due",
]
