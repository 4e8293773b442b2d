"""Estimation: nonlinear least-squares fits of plume models (6.1), Fisher information (6.2) and
the CRLB (6.3). Public names in docs/api.md; design notes in docs/estimation.md.
"""

from optsample.estimation.fisher import (
    CRITERIA,
    MAXIMISE,
    criterion,
    crlb,
    fim_expression,
    fisher_information,
    logdet_expression,
    logdet_spd,
    parameter_scale,
    scale_fim,
)
from optsample.estimation.nls import METHODS, Estimator, fit, t0_upper_bound
from optsample.estimation.prior import Prior
from optsample.estimation.result import Estimate
from optsample.estimation.start import global_start

__all__ = ["METHODS", "Estimate", "Estimator", "fit", "global_start", "t0_upper_bound", "CRITERIA",
           "MAXIMISE", "Prior", "crlb", "criterion", "fim_expression", "fisher_information",
           "logdet_expression", "logdet_spd", "parameter_scale", "scale_fim"]
