"""Static optimal designs: where fixed sensors (or samples) should be, from the Fisher information.

Candidates' information (:mod:`~optsample.design.candidates`), approximate designs (weights, D / A
/ E), their equivalence check, and exact ``n``-point designs; ``docs/static_designs.md`` gives the
formulation.
"""

from optsample.design.approximate import METHODS, ApproximateDesign, approximate_design
from optsample.design.candidates import grid_points, point_information, reachable, sensor_information
from optsample.design.criteria import DESIGN_CRITERIA, design_value
from optsample.design.equivalence import Equivalence, equivalence_check
from optsample.design.exact import ExactDesign, exact_design, exchange, round_design

__all__ = ["METHODS", "DESIGN_CRITERIA", "ApproximateDesign", "ExactDesign", "Equivalence",
           "approximate_design", "exact_design", "exchange", "round_design", "equivalence_check",
           "design_value", "point_information", "sensor_information", "grid_points", "reachable"]
