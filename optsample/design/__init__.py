"""Static optimal designs: where fixed sensors (or samples) should be, from the Fisher information.

* :func:`point_information`, :func:`sensor_information`: the candidates' elementary information
  matrices (6.2) in scaled parameters, at one parameter value or over parameter samples (ED);
* :func:`approximate_design`: weights on the candidates, D / A / E (convex; multiplicative
  algorithm or CasADi Ipopt; warm-startable) -> :class:`ApproximateDesign`;
* :func:`equivalence_check`: the Kiefer-Wolfowitz check of a D (or A) design and its gap ->
  :class:`Equivalence`;
* :func:`exact_design`, :func:`round_design`, :func:`exchange`: ``n``-point designs (efficient
  rounding, Fedorov exchange, optionally restricted to :func:`reachable` points) ->
  :class:`ExactDesign`.

See ``docs/static_designs.md`` for the formulation.
"""

from optsample.design.approximate import METHODS, ApproximateDesign, approximate_design
from optsample.design.candidates import grid_points, point_information, reachable, sensor_information
from optsample.design.criteria import DESIGN_CRITERIA, design_value
from optsample.design.equivalence import Equivalence, equivalence_check
from optsample.design.exact import ExactDesign, exact_design, exchange, round_design

__all__ = [
    "METHODS",
    "DESIGN_CRITERIA",
    "ApproximateDesign",
    "ExactDesign",
    "Equivalence",
    "approximate_design",
    "exact_design",
    "exchange",
    "round_design",
    "equivalence_check",
    "design_value",
    "point_information",
    "sensor_information",
    "grid_points",
    "reachable",
]
