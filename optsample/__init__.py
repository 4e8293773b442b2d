"""optsample: decide where mobile sensors should measure next.

Symbolic CasADi plume models, nonlinear least-squares fits with exact sensitivities, Fisher
information and D-optimal sampling, unicycle formations, source seeking in walled rooms, and C export.
This module must not import matplotlib or yaml.
"""

from __future__ import annotations

from optsample.errors import ConfigError, OptsampleError, SolverError
from optsample.estimation import (
    Estimate,
    Estimator,
    Prior,
    criterion,
    crlb,
    fim_expression,
    fisher_information,
    fit,
    global_start,
    logdet_expression,
    logdet_spd,
)
from optsample.models import PlumeModel, plume_model

__version__ = "0.1.0"

__all__ = ["__version__", "OptsampleError", "ConfigError", "SolverError", "PlumeModel",
           "plume_model", "fit", "Estimate", "Estimator", "Prior", "global_start",
           "fisher_information", "crlb", "criterion", "logdet_spd", "fim_expression",
           "logdet_expression"]
