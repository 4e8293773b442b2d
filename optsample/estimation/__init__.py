"""Estimation: nonlinear least-squares fits of plume models, Fisher information and the CRLB.

Public names (docs/api.md): :func:`fit`, :class:`Estimate`, :class:`Estimator`, :class:`Prior`,
:func:`global_start`, :func:`fisher_information` (6.2), :func:`crlb` (6.3), :func:`criterion`,
:func:`logdet_spd`, :func:`parameter_scale`, :func:`scale_fim`, :func:`fim_expression`,
:func:`logdet_expression`.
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

__all__ = [
    "METHODS",
    "Estimate",
    "Estimator",
    "fit",
    "global_start",
    "t0_upper_bound",
    "CRITERIA",
    "MAXIMISE",
    "Prior",
    "crlb",
    "criterion",
    "fim_expression",
    "fisher_information",
    "logdet_expression",
    "logdet_spd",
    "parameter_scale",
    "scale_fim",
]
