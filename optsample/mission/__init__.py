"""The closed loop of Section 6.1, Fig. 6.1: sample, fit, plan, move, record.

A :class:`MissionRun` holds one mission (its settings and its :class:`MissionState`) and takes one
sampling step per :meth:`~MissionRun.step`; :func:`mission` runs it to the end and returns the
frozen :class:`MissionLog`. The steps: :func:`take_sample` (1), :func:`fit_step` on the schedule
of :class:`FitPolicy` (2, (6.1)), :func:`plan_step` (3), :func:`move_centre` (4),
:func:`move_fleet` (5, (4.1), (4.8), (5.6)), the recorder (6); dropouts by :func:`drop_due`,
checked in advance by :func:`check_dropouts`. The full discussion is in docs/mission.md.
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
