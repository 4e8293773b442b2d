"""optsample.robots: unicycle kinematics, feedback linearisation, formations and their consensus.

Chapters 4 and 5 of the thesis. Independent of the estimation code.
"""

from __future__ import annotations

from optsample.robots.consensus import (
    DesignReport,
    consensus_derivative,
    consensus_eigenvalues,
    consensus_error_matrix,
    consensus_linear_map,
    consensus_matrices,
    consensus_step_matrices,
    design_report,
    extended_consensus_eigenvalues,
    extended_consensus_matrix,
)
from optsample.robots.controller import FleetState, FormationController, Rollout, StepInfo
from optsample.robots.formation import Formation, rotation
from optsample.robots.graph import CommunicationGraph
from optsample.robots.unicycle import (
    feedback_linearise_function,
    sensor_point,
    sensor_point_function,
    sensor_velocity,
    unicycle_function,
    unicycle_step,
    unicycle_step_numpy,
    unicycle_step_rk4,
)

__all__ = ["unicycle_function", "unicycle_step", "unicycle_step_rk4", "unicycle_step_numpy",
           "sensor_point", "sensor_point_function", "sensor_velocity",
           "feedback_linearise_function", "Formation", "rotation", "CommunicationGraph",
           "consensus_matrices", "consensus_eigenvalues", "consensus_derivative",
           "consensus_error_matrix", "consensus_linear_map", "consensus_step_matrices",
           "DesignReport", "design_report", "extended_consensus_matrix",
           "extended_consensus_eigenvalues", "FleetState", "StepInfo", "FormationController",
           "Rollout"]
